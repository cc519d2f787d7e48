"""The two run modes as a user starts them: ``graspgrid run`` (the default job through the scheduler on an
embedded two-worker Ray) and ``graspgrid serve`` (embedded Ray), each as a subprocess, stopped by PID."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pyarrow.dataset as ds
import pytest

from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.objects.catalog import resolve_object
from tests.ray_helpers import PROJECT_ROOT, expected_feasible, free_port, stop_pid, wait_http
from tests.security.test_ray_loopback import SocketWatcher, check_loopback_only

pytestmark = pytest.mark.cluster


def _env():
    return {k: v for k, v in os.environ.items() if not k.startswith(("GRASPGRID_", "RAY_ADDRESS"))}


# builtin box: 3 chunks (both workers), 548 feasible grasps simulated, some held
RUN_GRID = dict(step=0.03, so3_level=0, chunk_size=2048)


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_graspgrid_run_goes_through_the_scheduler(tmp_path):
    """``graspgrid run`` and then ``graspgrid evaluate`` on its job. While the run works, its whole process tree (the
    embedded Ray's GCS, raylet, agents and workers) listens on loopback only: finding 3 of tests/security/test_ray_loopback.py,
    checked on this run rather than on a second embedded Ray of its own."""
    grid = ["--step", str(RUN_GRID["step"]), "--level", str(RUN_GRID["so3_level"]), "--chunk-size", str(RUN_GRID["chunk_size"])]
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "run", *grid],
        cwd=tmp_path,
        env={**_env(), "PYTHONPATH": str(PROJECT_ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    watcher = SocketWatcher(proc.pid)
    watcher.start()
    try:
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        sockets = watcher.stop()
        stop_pid(proc)
    assert proc.returncode == 0, stderr[-3000:]
    check_loopback_only(sockets, "graspgrid run (embedded Ray)")
    summary = json.loads(stdout.strip().splitlines()[-1])
    plan = GridPlan.build(resolve_object("builtin:box").bounds, GridSpec(**RUN_GRID))
    assert summary["state"] == "succeeded" and summary["workers"] == 2 and summary["chunks"] == plan.num_chunks
    assert "results:" in stderr and "manifest:" in stderr
    dataset = tmp_path / "results" / "jobs" / summary["job_id"] / "dataset"  # relative --out: under the cwd
    assert summary["results"] == str(dataset)
    t = ds.dataset(dataset, format="parquet", partitioning="hive").to_table()
    want = expected_feasible(RUN_GRID)
    assert t.num_rows == summary["rows"] == summary["counts"]["feasible"] == want
    assert json.loads((dataset.parent / "manifest.json").read_text())["rows"] == want
    # the main job simulates every feasible grasp: the simulation columns are filled
    assert summary["simulated"] == want and 0 < summary["sim_succeeded"] < want
    assert t.column("sim_status").null_count == 0 and t.column("object_in_gripper").null_count == 0
    assert sum(t.column("object_in_gripper").to_pylist()) == summary["sim_succeeded"]

    # graspgrid evaluate: a sampler scored against that job, through the same scheduler
    def evaluate(*extra):
        return subprocess.run(
            [sys.executable, "-m", "cli.main", "evaluate", "--job", summary["job_id"], *extra],
            cwd=tmp_path,
            env={**_env(), "PYTHONPATH": str(PROJECT_ROOT)},
            capture_output=True,
            text=True,
            timeout=300,
        )

    e = evaluate(
        "--sampler",
        "antipodal",
        "--param",
        "alpha=pi/2",
        "--n",
        "300",
        "--chunk-samples",
        "100",
        "--eps",
        "10mm",
        "20mm",
        "--robust-eps",
        "20mm",
        "--gamma",
        "0.05",
    )
    assert e.returncode == 0, e.stderr[-3000:]
    ev = json.loads(e.stdout.strip().splitlines()[-1])
    assert ev["state"] == "succeeded" and ev["references"] == summary["sim_succeeded"]
    assert set(ev["cov1"]) == {"0.0872665", "0.174533"} and 0 <= ev["precision"] <= 1  # 10, 20 mm: omega = pi/360 rad/mm
    assert 0 <= ev["cov2"] <= ev["cov3"] <= 1
    assert ev["attempts"] >= 300 and ev["cpu_seconds"] > 0
    curves = json.loads(open(ev["curves"]).read())
    assert curves["checkpoints"][-1] == 300 and curves["params"]["alpha"] == pytest.approx(1.5707963267948966)
    assert open(ev["plot"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    samples = ds.dataset(ev["samples"], format="parquet", partitioning="hive").to_table()
    assert samples.num_rows == 300
    bad = evaluate("--sampler", "antipodal", "--param", "alpha=2", "--n", "10")
    assert bad.returncode == 2 and "alpha must be an angle" in bad.stderr
    unknown = evaluate("--sampler", "uniform", "--n", "10", "--store", str(tmp_path / "nowhere"))
    assert unknown.returncode == 2 and "no ledger.sqlite" in unknown.stderr


def test_graspgrid_serve_embedded_ray(tmp_path):
    port = free_port()
    env = {**_env(), "GRASPGRID_DEV_MODE": "1", "PYTHONPATH": str(PROJECT_ROOT)}
    with open(tmp_path / "serve.log", "wb") as log:
        p = subprocess.Popen(
            [sys.executable, "-m", "cli.main", "serve", "--port", str(port), "--workers", "2"],
            cwd=tmp_path,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    try:
        wait_http(f"http://127.0.0.1:{port}/readyz", 120, p)
        import httpx

        assert httpx.get(f"http://127.0.0.1:{port}/v1/jobs").status_code == 200  # dev mode: no token needed
    finally:
        stop_pid(p, signal.SIGTERM, timeout=30)
    log = (tmp_path / "serve.log").read_text()
    # uvicorn shuts down gracefully, then re-raises the SIGTERM it captured (so the exit status says SIGTERM)
    assert p.returncode in (0, -signal.SIGTERM), log[-3000:]
    assert "Application shutdown complete" in log, log[-3000:]
