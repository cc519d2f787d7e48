"""Chaos: kill Ray workers mid-chunk and SIGKILL the controller mid-job; the results stay exact.

Worker processes are found from the cluster's own process tree: the raylets this test
session started (their PIDs come from ``ray.cluster_utils.Cluster``'s node handles)
and, among their children, the workers whose process title says they are executing
a chunk task (``ray::run_chunk``). Ray's state API (``ray.util.state.list_workers``)
needs the dashboard, which the minimal ``ray`` install here does not have; it would
give the same PIDs. Only those PIDs are signalled.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from graspgrid.geometry.grid import GridSpec
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from scheduler.dispatch import Scheduler
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger
from tests.ray_helpers import ControllerProcess, cluster_raylet_pids, expected_feasible

pytestmark = [pytest.mark.chaos, pytest.mark.cluster]

# builtin box: 62 chunks; the worker-kill test simulates them (~1-2 s a chunk), so a kill lands inside a chunk
# and the job lasts long enough for several kills however fast the machine is
CHAOS_GRID = dict(step=0.02, so3_level=1, chunk_size=2048)
MIN_AGE_S = 4.0  # only kill warm workers: a fresh one is most likely still starting the retry of the chunk just killed


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _age_s(pid: int) -> float:
    start_ticks = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    return uptime - start_ticks / os.sysconf("SC_CLK_TCK")


def busy_chunk_workers(cluster, min_age_s: float = 0.0) -> list[int]:
    """PIDs of this cluster's worker processes executing a chunk task right now, oldest first."""
    pids = []
    for raylet in cluster_raylet_pids(cluster):
        for pid in _children(raylet):
            try:
                title = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
            except OSError:
                continue
            try:
                age = _age_s(pid)
            except (OSError, ValueError, IndexError):
                continue
            if title.startswith(b"ray::run_chunk") and age >= min_age_s:
                pids.append((age, pid))
    return [pid for _, pid in sorted(pids, reverse=True)]


@pytest.fixture(scope="module")
def chaos_feasible():
    return expected_feasible(CHAOS_GRID)


def test_killing_workers_mid_chunk_loses_and_duplicates_nothing(ray_cluster, tmp_path, chaos_feasible):
    box = resolve_object("builtin:box")
    ledger = Ledger(str(tmp_path / "ledger.sqlite"))
    store = ResultsStore(tmp_path / "store")
    register_object(ledger, store, box)
    from graspgrid.simulation.spec import SimulationSpec

    job, _ = submit_job(ledger, GridJobSpec(box.object_id, GridSpec(**CHAOS_GRID), SimulationSpec()))
    assert job.num_chunks >= 50
    sched = Scheduler(ledger, store, max_in_flight=2, max_retries=4).start()
    killed = []
    try:
        deadline = time.monotonic() + 240
        while (len(killed) < 6 and time.monotonic() < deadline and ledger.get_job(job.job_id).state == "running") or ledger.get_job(
            job.job_id
        ).state == "queued":
            busy = busy_chunk_workers(ray_cluster, MIN_AGE_S)
            if busy:
                time.sleep(0.03)  # well inside the chunk
                try:
                    os.kill(busy[0], signal.SIGKILL)
                    killed.append(busy[0])
                except ProcessLookupError:
                    pass
                time.sleep(0.3)
            else:
                time.sleep(0.02)
        j = sched.wait_job(job.job_id, timeout=300)
    finally:
        sched.stop()
    assert len(killed) >= 5, killed
    assert j.state == "succeeded" and j.chunks_failed == 0
    t = store.dataset(job.job_id).to_table()
    ids = t.column("grasp_id").to_pylist()
    assert len(ids) == chaos_feasible and len(set(ids)) == chaos_feasible  # 0 lost, 0 duplicated
    stats = ledger.attempt_stats(job.job_id)
    # Attempts are counted from markers each execution writes first: a kill that lands before the
    # marker is written (worker start-up) is not an attempt at the chunk.
    # (a retried chunk can be killed again on its new worker, so distinct retried chunks may be fewer)
    print(f"killed {len(killed)} workers; attempts {stats}")
    assert stats.chunks_retried >= 1 and stats.attempts >= j.num_chunks + 3, stats
    assert stats.submissions == j.num_chunks  # Ray's own retries did it, not the controller


def test_controller_sigkill_and_restart_resumes(ray_cluster, tmp_path, chaos_feasible):
    import trimesh

    ctl = ControllerProcess(tmp_path, ray_cluster.address, extra_env={"GRASPGRID_MAX_IN_FLIGHT": "2"}).start()
    try:
        with ctl.client() as api:
            ply = trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), encoding="binary")
            oid = api.post("/v1/objects", params={"format": "ply"}, content=ply).json()["object_id"]
            grid = {"step": CHAOS_GRID["step"], "so3_level": CHAOS_GRID["so3_level"]}
            job_id = api.post(
                "/v1/jobs", json={"object_id": oid, "grid": grid, "simulate": False, "chunk_size": CHAOS_GRID["chunk_size"]}
            ).json()["job_id"]
            seen = []
            while True:
                j = api.get(f"/v1/jobs/{job_id}").json()
                seen.append(j["chunks"]["done"])
                if j["chunks"]["done"] >= j["chunks"]["total"] // 2:
                    break
                time.sleep(0.05)
        ctl.kill()
        ledger = Ledger(str(tmp_path / "ledger.sqlite"))
        before = {m["chunk"] for m in ledger.committed(job_id)}
        assert len(before) >= seen[-1]
        ctl.start()
        with ctl.client() as api:
            while True:
                j = api.get(f"/v1/jobs/{job_id}").json()
                seen.append(j["chunks"]["done"])
                if j["state"] != "running":
                    break
                time.sleep(0.2)
    finally:
        ctl.stop()
    assert seen == sorted(seen)  # progress never went backwards across the restart
    assert j["state"] == "succeeded" and j["rows"] == chaos_feasible
    store = ResultsStore(tmp_path / "store")
    ids = store.dataset(job_id).to_table().column("grasp_id").to_pylist()
    assert len(ids) == chaos_feasible and len(set(ids)) == chaos_feasible
    final = {m["chunk"]: m["attempt"] for m in ledger.committed(job_id)}
    assert all(final[k] == 1 for k in before)  # committed before the kill: not redone
