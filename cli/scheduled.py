"""Running ledger jobs through the real scheduler on Ray from the CLI (``graspgrid run`` / ``evaluate``).

Connects to ``--ray-address`` (or ``RAY_ADDRESS``) or starts an embedded local Ray of
``workers`` CPUs on loopback, runs the dispatch loop of :mod:`scheduler.dispatch` until
the job is finished and its manifest written, showing a progress bar, and shuts the
embedded Ray down again. The ledger is by default the store's (``<store>/ledger.sqlite``,
:func:`cli.common.default_ledger`), so an interrupted command resumes where it stopped when
run again.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from rich.console import Console

from .progress import CommandProgress

if TYPE_CHECKING:
    from scheduler.ledger_rows import JobRow


def run_scheduled(
    ledger,
    store,
    job_id: str,
    console: Console,
    *,
    ray_address: str | None,
    workers: int,
    headline,
    label: str = "run",
    quiet: bool = False,
) -> tuple[JobRow, dict, float]:
    """Dispatch until job ``job_id`` is finished; returns (its ledger row, Ray info, wall seconds).

    ``headline(info) -> str`` is printed once Ray is up. Progress (:class:`~cli.progress.CommandProgress`,
    named ``label``; none when ``quiet``) polls the ledger's chunks done (committed or failed)
    and poses done.
    """
    import ray

    from scheduler.dispatch import Scheduler
    from scheduler.raycluster import connect_ray

    t0 = time.perf_counter()
    info = connect_ray(ray_address, num_workers=workers)
    console.print(headline(info))
    sched = Scheduler(ledger, store).start()
    try:
        j = ledger.get_job(job_id)
        with CommandProgress(label, j.num_chunks, quiet=quiet, initial=j.chunks_done + j.chunks_failed) as progress:
            while True:
                j = ledger.get_job(job_id)
                progress.update(j.chunks_done + j.chunks_failed, note=f"{j.poses_done:,} poses")
                if j.state not in ("queued", "running") and j.manifest_at is not None:
                    break
                time.sleep(0.2)
    finally:
        sched.stop()
        if info["mode"] == "embedded":
            ray.shutdown()
    return j, info, time.perf_counter() - t0
