"""``graspgrid grasps``: up to n diverse held grasps of an object, found by the adaptive sampler on Ray.

``graspgrid grasps --object FILE|builtin:box|ycb:NAME [--gripper G] --n 1000 --budget-s 600 [--batch B]
[--seed S] [--store S] [--ledger L] [--out DIR] [--format acronym|graspgen|npz ...]``

Submits a *grasp job* (:mod:`scheduler.grasp_jobs`, :mod:`graspgrid.scoring.grasp_job`) to the
ledger (``--ledger``, default ``<store>/ledger.sqlite``) and runs it through the scheduler on an
embedded local Ray of ``--workers`` CPUs (or ``--ray-address``), like ``graspgrid run``: batch k of
the adaptive sampler is chunk k, proposed from the labels of batches < k and simulated in MuJoCo
on a worker. It stops at n held grasps, or when the job's **CPU-seconds** (the workers' process
time: sampling, filtering, the sampler's model, simulation) reach ``--budget-s``, or at
``--max-sims`` simulations (default 50 n). Progress: held so far, simulations, held per CPU-second.
The result is up to n of the held grasps, chosen by farthest-point sampling under ρ, written as the
grid jobs' exports (ACRONYM ``.h5``, GraspGen ``.json``, ``.npz``; ``graspgrid export``'s layouts)
and a Parquet pose table, in ``<store>/jobs/<id>/evaluation/`` and, with ``--out DIR``, copied to
``DIR/grasps.<ext>`` (the formats of ``--format``, default all three). Any of them can be scored
against a dense reference: ``graspgrid score --reference JOB --grasps DIR/grasps.npz``.

The same request again (same object, gripper, n, budget, batch, seed) finds the finished job and
prints it without running anything (an idempotency key of the request); an interrupted command
resumes where it stopped. Bad input — n ≤ 0, a budget ≤ 0, a batch out of range, an object with no
feasible grasp for the gripper after a bounded search (the count named) — exits 2 before Ray starts.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

from graspgrid.io.export import FORMATS
from graspgrid.scoring.grasp_job import DEFAULT_BATCH, FEASIBLE_SEARCH, GraspJobSpec

from .common import (
    add_gripper_arg,
    add_ledger_arg,
    add_object_args,
    add_store_arg,
    gripper_from_args,
    ledger_path,
    object_from_args,
    print_json,
)
from .progress import CommandProgress, add_quiet_arg, stderr_console


def register(sub) -> None:
    p = sub.add_parser("grasps", help="up to N diverse held grasps of an object by the adaptive sampler (simulated on Ray)")
    add_object_args(p)
    add_gripper_arg(p)
    p.add_argument("--n", type=int, default=1000, help="held grasps wanted (default 1000)")
    p.add_argument("--budget-s", type=float, default=600.0, help="budget in CPU-seconds of the workers (default 600)")
    p.add_argument("--batch", type=int, default=DEFAULT_BATCH, help=f"poses per batch = per Ray task (default {DEFAULT_BATCH})")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    p.add_argument("--max-sims", type=int, default=0, help="simulations at most (default 50 n)")
    p.add_argument(
        "--search",
        type=int,
        default=FEASIBLE_SEARCH,
        help=f"candidates per explorer of the bounded search for a feasible grasp before the job is queued (default {FEASIBLE_SEARCH:,})",
    )
    add_store_arg(p)
    add_ledger_arg(p)
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="copy the result files to DIR/grasps.<ext>")
    p.add_argument(
        "--format",
        action="append",
        choices=list(FORMATS),
        default=None,
        help="export format(s) copied to --out; repeatable (default: acronym, graspgen and npz)",
    )
    p.add_argument("--workers", type=int, default=2, help="Ray workers (CPUs) of the embedded local Ray (default 2)")
    p.add_argument("--ray-address", default=None, help="run on this Ray cluster instead of an embedded one")
    add_quiet_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from graspgrid.io.results_store import ResultsStore
    from scheduler.grasp_jobs import grasp_job_progress, submit_grasp_job
    from scheduler.jobs import register_object
    from scheduler.ledger import Ledger

    console = stderr_console(args.quiet)
    obj = object_from_args(args)
    store = ResultsStore(args.store)
    gripper, grippers = gripper_from_args(args, store)
    spec = GraspJobSpec(  # SpecError (exit 2) for n, budget, batch, seed out of range: before Ray starts
        object_id=obj.object_id, n=args.n, budget_s=args.budget_s, gripper=gripper, batch=args.batch, seed=args.seed, max_sims=args.max_sims
    )
    path = ledger_path(args)
    path.parent.mkdir(parents=True, exist_ok=True)
    ledger = Ledger(str(path), owner=True)
    try:
        register_object(ledger, store, obj)
        key = "cli-grasps-" + hashlib.sha256(json.dumps(spec.to_dict(), sort_keys=True).encode()).hexdigest()[:32]
        job, created = submit_grasp_job(ledger, store, spec, grippers=grippers, obj=obj, idempotency_key=key, search_limit=args.search)
        if not created and job.state in ("failed", "cancelled"):  # run a failed request again as a new job
            job, created = submit_grasp_job(ledger, store, spec, grippers=grippers, obj=obj, search_limit=args.search)
        console.print(
            f"[bold]graspgrid grasps[/]: {obj.name} ({obj.object_id}), gripper {gripper}, n = {spec.n:,}, "
            f"budget {spec.budget_s:g} CPU-s, batches of {spec.batch}, job {job.job_id}" + ("" if created else " (found: resumed)")
        )
        wall = _dispatch(ledger, store, job.job_id, args, spec, console, grasp_job_progress)
        j = ledger.get_job(job.job_id)
        prog = grasp_job_progress(ledger, j)
    finally:
        ledger.close()
    files = {}
    if j.state == "succeeded":
        formats = args.format or list(FORMATS)
        for fmt in formats:
            name = "grasps" + FORMATS[fmt]
            files[fmt] = str(Path(store.job_dir(j.job_id)) / "evaluation" / name)
            if args.out is not None:
                args.out.mkdir(parents=True, exist_ok=True)
                dest = args.out / name
                dest.write_bytes(store.read_eval_file(j.job_id, name))
                files[fmt] = str(dest)
    result = prog["result"] or {}
    console.print(
        f"{j.state} in {wall:.1f} s: {result.get('grasps', 0):,} diverse held grasps of {prog['held']:,} held in "
        f"{prog['simulated']:,} simulations ({prog['batches']} batches, {prog['cpu_seconds']:.1f} CPU-s, stop: {prog['stop']})"
        + (f"; FAILED: {j.error}" if j.state != "succeeded" else "")
        + "".join(f"\n{fmt}: {f}" for fmt, f in files.items())
    )
    print_json(
        {
            "job_id": j.job_id,
            "state": j.state,
            "object": obj.name,
            "object_id": obj.object_id,
            "spec": j.spec,
            **prog,
            "files": files,
            "seconds": round(wall, 3),
        }
    )
    return 0 if j.state == "succeeded" else 1


def _dispatch(ledger, store, job_id: str, args, spec: GraspJobSpec, console, progress_of) -> float:
    """Run the scheduler on Ray until the job is finished and published; wall seconds. Progress: held of n."""
    import ray

    from scheduler.dispatch import Scheduler
    from scheduler.raycluster import connect_ray

    t0 = time.perf_counter()
    j = ledger.get_job(job_id)
    if j.state not in ("queued", "running") and j.manifest_at is not None:
        return 0.0
    info = connect_ray(args.ray_address, num_workers=args.workers)
    console.print(f"on Ray ({info['mode']}, {info['cpus']} CPUs)")
    sched = Scheduler(ledger, store).start()
    try:
        with CommandProgress("grasps", spec.n, unit="held", quiet=args.quiet, initial=min(j.sim_succeeded, spec.n)) as bar:
            seen = -1
            while True:
                j = ledger.get_job(job_id)
                if j.chunks_done != seen:
                    seen = j.chunks_done
                    p = progress_of(ledger, j)
                    rate = f", {p['held_per_cpu_s']:.3g} held/CPU-s" if p["held_per_cpu_s"] else ""
                    bar.update(
                        min(p["held"], spec.n),
                        note=f"{p['simulated']:,} simulations in {p['batches']} batches, {p['cpu_seconds']:.1f} CPU-s{rate}",
                    )
                if j.state not in ("queued", "running") and j.manifest_at is not None:
                    break
                time.sleep(0.2)
    finally:
        sched.stop()
        if info["mode"] == "embedded":
            ray.shutdown()
    return time.perf_counter() - t0
