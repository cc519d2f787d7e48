"""Test helpers: one real two-node Ray cluster on loopback per test session, a moto S3 server,
a controller (uvicorn) subprocess, tiny grids.

The cluster is ``ray.cluster_utils.Cluster``: a head node and a second node, one CPU each,
both on 127.0.0.1 with Ray's single-machine mode on (:func:`scheduler.raycluster.loopback_only`),
so every Ray port listens on loopback only. It is torn down by ``Cluster.shutdown()``, which stops
exactly the processes it started (by their handles/PIDs) — never ``ray stop`` or
anything matching by name. Every process this module starts it also stops by PID.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.executable).parent
TOKEN = "test-token-0123456789abcdef"
TINY = dict(step=0.02, so3_level=0, chunk_size=256)  # builtin box: 15,312 poses in 60 chunks

_cluster = None


def get_cluster():
    """The session's two-node loopback cluster (started on first use); this process is connected as a driver."""
    global _cluster
    if _cluster is None:
        import ray
        from ray.cluster_utils import Cluster

        # The machine is shared: keep Ray's memory monitor from killing test workers when
        # *other* processes use the memory (the chaos tests count every attempt).
        os.environ.setdefault("RAY_memory_monitor_refresh_ms", "0")
        # Ray starts its workers at nice 15 (RAY_worker_niceness): beside any CPU-bound process at nice 0 (the other
        # xdist worker's in-process tests, the slow suite, another run) they get a few per cent of a core, chunks take
        # tens of times longer and the timing of the chaos tests' kills goes wrong. The test cluster's workers (and the
        # embedded Ray of the CLI and controller processes the tests start) compete on equal terms.
        os.environ.setdefault("RAY_worker_niceness", "0")
        from scheduler.raycluster import LOOPBACK, loopback_only

        loopback_only()
        c = Cluster(
            initialize_head=True,
            head_node_args=dict(num_cpus=1, node_ip_address=LOOPBACK, include_dashboard=False),
            enable_token_auth=False,
        )
        c.add_node(num_cpus=1, node_ip_address=LOOPBACK)
        c.wait_for_nodes()
        ray.init(address=c.address, namespace="graspgrid-tests", log_to_driver=False)
        _cluster = c
    return _cluster


def shutdown_cluster() -> None:
    global _cluster
    if _cluster is not None:
        import ray

        ray.shutdown()
        _cluster.shutdown()
        _cluster = None


def cluster_raylet_pids(cluster) -> list[int]:
    return [p.process.pid for n in cluster.list_all_nodes() for p in n.all_processes.get("raylet", [])]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float = 60.0, proc: subprocess.Popen | None = None) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"{proc.args} exited with {proc.returncode}")
        try:
            if httpx.get(url, timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise TimeoutError(f"{url} not ready after {timeout} s")


def stop_pid(proc: subprocess.Popen, sig=signal.SIGTERM, timeout: float = 15) -> None:
    """Stop one process we started, by its PID (SIGKILL if it does not exit in time)."""
    if proc.poll() is None:
        os.kill(proc.pid, sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)


class ControllerProcess:
    """``python -m service`` as a subprocess joined to ``ray_address``, on a free loopback port."""

    def __init__(
        self,
        tmp: Path,
        ray_address: str,
        *,
        store: str | None = None,
        token: str | None = TOKEN,
        extra_env: dict | None = None,
        log_name: str = "controller.log",
    ):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {
            **os.environ,
            "GRASPGRID_STORE": store or str(tmp / "store"),
            "GRASPGRID_LEDGER": str(tmp / "ledger.sqlite"),
            "GRASPGRID_PORT": str(self.port),
            "GRASPGRID_HOST": "127.0.0.1",
            "RAY_ADDRESS": ray_address,
            **(extra_env or {}),
        }
        if token:
            self.env["GRASPGRID_TOKEN"] = token
        self.log = tmp / log_name
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 90) -> ControllerProcess:
        with open(self.log, "ab") as fh:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "service"], cwd=PROJECT_ROOT, env=self.env, stdout=fh, stderr=subprocess.STDOUT
            )
        try:
            wait_http(self.url + "/readyz", timeout, self.proc)
        except Exception:
            self.stop()
            raise RuntimeError(f"controller did not start; log:\n{self.log.read_text()[-3000:]}") from None
        return self

    def kill(self) -> None:
        stop_pid(self.proc, signal.SIGKILL)

    def stop(self) -> None:
        if self.proc is not None:
            stop_pid(self.proc)

    def client(self, token: str | None = TOKEN):
        import httpx

        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=60)


def submit_and_finish(api, body: dict, timeout: float = 300) -> dict:
    """POST ``body`` to /v1/jobs on a test controller (an httpx client), poll until the job ends; its status.

    Fails the test unless the job succeeded.
    """
    r = api.post("/v1/jobs", json=body)
    assert r.status_code == 201, r.text
    job_id = r.json()["job_id"]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        j = api.get(f"/v1/jobs/{job_id}").json()
        if j["state"] not in ("queued", "running"):
            assert j["state"] == "succeeded", j
            return j
        time.sleep(0.3)
    raise TimeoutError(job_id)


class MotoServer:
    """moto's S3-compatible server on 127.0.0.1 (a real HTTP server), stopped by PID."""

    def __init__(self, tmp: Path):
        self.port = free_port()
        self.endpoint = f"127.0.0.1:{self.port}"
        self.log = tmp / "moto.log"
        exe = VENV_BIN / "moto_server"
        with open(self.log, "wb") as fh:
            self.proc = subprocess.Popen([str(exe), "-H", "127.0.0.1", "-p", str(self.port)], stdout=fh, stderr=subprocess.STDOUT)
        wait_http(f"http://{self.endpoint}/moto-api/", 30, self.proc)

    def uri(self, bucket: str, prefix: str = "results") -> str:
        return (
            f"s3://testing:testing@{bucket}/{prefix}?endpoint_override={self.endpoint}&scheme=http"
            "&region=us-east-1&allow_bucket_creation=true"
        )

    def make_bucket(self, bucket: str) -> None:
        import pyarrow.fs as pafs

        fs, _ = pafs.FileSystem.from_uri(self.uri(bucket))
        fs.create_dir(bucket)

    def stop(self) -> None:
        stop_pid(self.proc)


def expected_feasible(grid: dict | None = None) -> int:
    """Feasible poses of the builtin box on a grid, computed in-process (no Ray)."""
    from graspgrid.filtering.exact import FeasibilityFilter, Outcome
    from graspgrid.geometry.grid import GridPlan, GridSpec
    from graspgrid.objects.catalog import resolve_object

    g = grid or TINY
    obj = resolve_object("builtin:box")
    spec = GridSpec(**g)
    plan = GridPlan.build(obj.bounds, spec)
    flt = FeasibilityFilter(obj, spec.gripper_description())
    n = 0
    for k in range(plan.num_chunks):
        c = plan.chunk(k)
        n += int((flt.classify(c.positions, c.quats) == Outcome.FEASIBLE).sum())
    return n


@pytest.fixture(scope="session")
def ray_cluster():
    return get_cluster()
