"""Chaos: kill Ray workers mid-chunk and SIGKILL the controller mid-job; the results stay exact.

Worker processes are found from the cluster's own process tree: the raylets this test
session started (their PIDs come from ``ray.cluster_utils.Cluster``'s node handles)
and, among their children, the workers whose process title says they are executing
a chunk task (``ray::run_chunk``). Ray's state API (``ray.util.state.list_workers``)
needs the dashboard, which the minimal ``ray`` install here does not have; it would
give the same PIDs. Only those PIDs are signalled.

A kill is aimed at a *warm* worker (one seen finishing a chunk before) that has been inside
its current chunk for a while, so that it lands after the attempt marker the chunk task
writes first. The test used to aim at workers by process age (>= 4 s), which fails on a
loaded machine (beside the slow suite, or any other run): a replacement worker is 4 s old
while it is still starting, unpickling its first task and building its processor, so kills
landed before the marker (6 kills, 0 attempts counted: ``attempts >= num_chunks + 3`` failed)
and hit the first two chunks over and over (3 kills each against Ray's 4 retries: one kill
more on one of them and the controller, not Ray, would have had to resubmit it).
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
MIN_BUSY_S = 0.5  # this long inside its current chunk: well past the attempt marker, the first thing a chunk task writes
KILLS, MAX_KILLS = 6, 10  # kills wanted (more while fewer than 3 landed after a marker), and at most
# Ray's retries per task, above MAX_KILLS: however the kills fall on chunks, Ray's own retries absorb them all
MAX_RETRIES = MAX_KILLS + 1


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


class ChunkWorkers:
    """The cluster's worker processes, by polling their process titles (``ray::run_chunk`` while they execute a chunk).

    A worker is warm once it has been seen leaving ``ray::run_chunk`` (it finished a chunk: its imports are done and
    its processor is built), so a chunk it starts writes its attempt marker within milliseconds.
    """

    def __init__(self, cluster):
        self.cluster = cluster
        self.busy_since: dict[int, float] = {}  # pid -> when it was first seen in its current chunk
        self.finished: set[int] = set()  # pids seen finishing a chunk

    def poll(self) -> None:
        now, busy = time.monotonic(), set()
        for raylet in cluster_raylet_pids(self.cluster):
            for pid in _children(raylet):
                try:
                    title = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0]
                except OSError:
                    continue
                if title.startswith(b"ray::run_chunk"):
                    busy.add(pid)
                    self.busy_since.setdefault(pid, now)
        for pid in set(self.busy_since) - busy:
            del self.busy_since[pid]
            self.finished.add(pid)

    def target(self, min_busy_s: float) -> int | None:
        """The warm worker longest inside its current chunk, if that is at least ``min_busy_s``."""
        now = time.monotonic()
        ready = [(now - t, pid) for pid, t in self.busy_since.items() if pid in self.finished and now - t >= min_busy_s]
        return max(ready)[1] if ready else None


def extra_attempts(store: ResultsStore, job_id: str) -> int:
    """Attempts beyond each chunk's first so far, from the attempt markers (what the ledger counts when chunks commit)."""
    root = Path(store.job_dir(job_id)) / "attempts"
    dirs = list(root.iterdir()) if root.is_dir() else []
    return sum(max(0, sum(not f.name.startswith(".") for f in d.iterdir()) - 1) for d in dirs)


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
    sched = Scheduler(ledger, store, max_in_flight=2, max_retries=MAX_RETRIES).start()
    workers, killed = ChunkWorkers(ray_cluster), []

    def more_kills() -> bool:
        wanted = len(killed) < KILLS or extra_attempts(store, job.job_id) < 3
        return wanted and len(killed) < MAX_KILLS

    try:
        deadline = time.monotonic() + 240
        while (more_kills() and time.monotonic() < deadline and ledger.get_job(job.job_id).state == "running") or ledger.get_job(
            job.job_id
        ).state == "queued":
            workers.poll()
            pid = workers.target(MIN_BUSY_S)
            if pid is not None:
                try:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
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
