"""Finding 3: the embedded Ray listened on every interface (gcs_server, raylet, workers and the driver on
``*:PORT``), though the README said loopback; unauthenticated Ray lets whoever reaches it run code.

Each test lists the listening TCP sockets of a whole process tree (psutil: the process and every
descendant, Ray's GCS, raylet, agents and workers included) while it works, and finds none on an
address other than loopback. The listing is printed (``pytest -s`` shows it). The embedded Ray of ``graspgrid run``
is checked the same way by tests/scheduler/test_run_modes.py, on the run that test makes (one embedded Ray, not two).
"""

from __future__ import annotations

import ipaddress
import os
import subprocess
import threading
import time

import psutil
import pytest

from tests.ray_helpers import PROJECT_ROOT, TOKEN, VENV_BIN, free_port, stop_pid, wait_http

from .conftest import box_ply

pytestmark = pytest.mark.cluster


def _loopback(ip: str) -> bool:
    addr = ipaddress.ip_address(ip)
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        addr = addr.ipv4_mapped
    return addr.is_loopback


def listening(root_pid: int) -> list[tuple[int, str, str, int]]:
    """(pid, process name, address, port) of every listening TCP socket of ``root_pid`` and its descendants."""
    try:
        root = psutil.Process(root_pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []
    pids = {p.pid: p for p in procs}
    out = []
    for c in psutil.net_connections(kind="tcp"):
        if c.status == psutil.CONN_LISTEN and c.pid in pids:
            try:
                name = pids[c.pid].name()
            except psutil.NoSuchProcess:
                continue
            out.append((c.pid, name, c.laddr.ip, c.laddr.port))
    return sorted(set(out))


class SocketWatcher(threading.Thread):
    """Polls :func:`listening` every 0.2 s until stopped, collecting every socket it saw."""

    def __init__(self, pid: int):
        super().__init__(daemon=True)
        self.pid, self.seen, self.halt = pid, set(), threading.Event()

    def run(self) -> None:
        while not self.halt.is_set():
            self.seen.update(listening(self.pid))
            time.sleep(0.2)

    def stop(self) -> list:
        self.halt.set()
        self.join(10)
        self.seen.update(listening(self.pid))
        return sorted(self.seen)


def check_loopback_only(sockets: list, label: str) -> None:
    print(f"\n{label}: {len(sockets)} listening sockets")
    for pid, name, ip, port in sockets:
        print(f"  {ip}:{port}  pid {pid} {name}")
    names = {n for _, n, _, _ in sockets}
    assert any("gcs_server" in n for n in names) and any("raylet" in n for n in names), names  # Ray's servers were seen
    open_ = [s for s in sockets if not _loopback(s[2])]
    assert not open_, f"listening beyond loopback: {open_}"


def _env(tmp) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "GRASPGRID_RAY_ADDRESS", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")}
    env.update(GRASPGRID_TOKEN=TOKEN, GRASPGRID_STORE=str(tmp / "store"), GRASPGRID_LEDGER=str(tmp / "ledger.sqlite"))
    return env


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_embedded_ray_of_serve_listens_on_loopback_only(tmp_path):
    import httpx

    port = free_port()
    env = {**_env(tmp_path), "GRASPGRID_PORT": str(port), "GRASPGRID_LOCAL_WORKERS": "2"}
    with open(tmp_path / "serve.log", "wb") as log:
        proc = subprocess.Popen([str(VENV_BIN / "graspgrid"), "serve"], cwd=PROJECT_ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    watcher = SocketWatcher(proc.pid)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_http(url + "/readyz", 120, proc)
        watcher.start()
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60) as api:
            oid = api.post("/v1/objects", params={"format": "ply"}, content=box_ply()).json()["object_id"]
            body = {"object_id": oid, "grid": {"step": 0.04, "so3_level": 0}, "chunk_size": 64}
            job = api.post("/v1/jobs", json=body).json()["job_id"]
            deadline = time.monotonic() + 180
            while api.get(f"/v1/jobs/{job}").json()["state"] in ("queued", "running") and time.monotonic() < deadline:
                time.sleep(0.3)
            assert api.get(f"/v1/jobs/{job}").json()["state"] == "succeeded"
        check_loopback_only(watcher.stop(), "graspgrid serve (embedded Ray, one simulated job)")
    finally:
        watcher.halt.set()
        stop_pid(proc)


def test_the_test_cluster_listens_on_loopback_only(ray_cluster):
    sockets = listening(os.getpid())
    assert sum("raylet" in n for _, n, _, _ in sockets) >= 2 * 2  # two nodes, each a node manager and an object manager
    check_loopback_only(sockets, "the tests' two-node cluster (this pytest process's tree)")
