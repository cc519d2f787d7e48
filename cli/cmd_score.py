"""``graspgrid score``: score grasp sets (any format of :mod:`graspgrid.io.grasp_formats`) against a finished reference job.

``graspgrid score --reference JOB --grasps FILE [--grasps FILE2 ...] [--format F] [--camera-to-object C.npy]
[--store S] [--ledger L] [--eps E ...] [--report DIR]``: the reference (``--job`` is the same option, the
spelling of the other commands) is a succeeded grid job of results store ``--store`` recorded in ``--ledger``
(default ``<store>/ledger.sqlite``). Each file is read, checked and converted to the ACRONYM hand frame of the
reference's gripper, stored in the store (``grasp_sets/<id>``, as ``POST /v1/grasp-sets`` does) and scored
by a benchmark job (:mod:`scheduler.benchmarks`, :mod:`workers.benchmark_task`) on an embedded two-worker
Ray or ``--ray-address``: every grasp filtered with the reference's gripper, the feasible ones simulated with
its simulation spec, then precision, feasible share, cov1 per ε, cov2, cov3, robust coverage and (with
scores) top-k curves, in ``<store>/jobs/<benchmark id>/evaluation/score.json``. A set scored before is not
run again (the same job, found by its idempotency key) unless that benchmark failed or was cancelled: then
it is run again as a new job. ``--report DIR`` also writes ``report.md``,
``report.json`` and ``coverage.png`` with every set and every ``--evaluation JOB`` (a finished sampler
evaluation of the same reference) side by side. Bad input (a file, a row, a job) exits 2 naming it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from graspgrid.errors import GraspSetError, SpecError

from .cmd_coverage import add_metric_args, parse_eps
from .common import add_ledger_arg, add_store_arg, ledger_path, print_json, require
from .progress import CommandProgress, add_quiet_arg, stderr_console


def register(sub) -> None:
    from graspgrid.io.grasp_formats import FORMATS

    p = sub.add_parser("score", help="score grasp sets (ACRONYM h5, GraspGen, npz, npy, graspnet, ...) against a finished reference job")
    p.add_argument("--reference", "--job", dest="job", metavar="ID", default=None, help="the reference: a succeeded grid job (required)")
    require(p, "job", "--reference")
    p.add_argument("--grasps", action="append", default=[], metavar="FILE", help="a grasp set file; repeatable")
    p.add_argument("--format", choices=FORMATS, default=None, help="the files' format (default: detected from each file)")
    p.add_argument(
        "--camera-to-object", default=None, metavar="FILE.npy", help="(4,4) camera-to-object transform [m] of camera-frame grasps"
    )
    p.add_argument(
        "--evaluation", action="append", default=[], metavar="JOB", help="a finished sampler evaluation to add to --report; repeatable"
    )
    p.add_argument("--report", default=None, metavar="DIR", help="write report.md, report.json and coverage.png here")
    p.add_argument("--chunk-samples", type=int, default=1000, help="grasps per chunk / Ray task (default 1000)")
    add_metric_args(p, eps_default="1x and 2x the reference's resolution")
    add_store_arg(p, help="results store holding the reference job (default ./results)")
    add_ledger_arg(p)
    p.add_argument("--workers", type=int, default=2, help="Ray workers of the embedded local Ray (default 2)")
    p.add_argument("--ray-address", default=None, help="run on this Ray cluster instead of an embedded one")
    add_quiet_arg(p)
    p.set_defaults(func=run)


def _camera(path: str | None) -> np.ndarray | None:
    if path is None:
        return None
    try:
        C = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SpecError(f"--camera-to-object {path}: not a readable .npy file ({e})") from None
    if np.shape(C) != (4, 4):
        raise SpecError(f"--camera-to-object {path}: a (4,4) transform, got shape {np.shape(C)}")
    return np.asarray(C, np.float64)


def _read_sets(args, gripper) -> list:
    """Every --grasps file as a GraspSet in the reference gripper's frame; SpecError naming the file first."""
    from graspgrid.io.grasp_formats import read_grasp_set
    from graspgrid.scoring.benchmark_spec import MAX_GRASPS

    if not args.grasps and not args.evaluation:
        raise SpecError("give a grasp set (--grasps FILE) or a sampler evaluation (--evaluation JOB) to score")
    C = _camera(args.camera_to_object)
    sets = []
    for f in args.grasps:
        path = Path(f)
        if not path.is_file():
            raise SpecError(f"--grasps {f}: no such file")
        try:
            sets.append(
                read_grasp_set(path.read_bytes(), args.format, gripper=gripper, camera_to_object=C, max_grasps=MAX_GRASPS, name=path.stem)
            )
        except GraspSetError as e:
            raise SpecError(f"--grasps {f}: {e}") from None
    return sets


def _evaluation_curves(ledger, store, eid: str, reference: str) -> dict:
    job = ledger.get_job(eid)
    if job is None or job.kind != "evaluation":
        raise SpecError(f"--evaluation {eid}: not an evaluation job in this ledger")
    if job.spec.get("reference_job_id") != reference:
        raise SpecError(f"--evaluation {eid}: it was scored against reference {job.spec.get('reference_job_id')}, not {reference}")
    if job.state != "succeeded":
        raise SpecError(f"--evaluation {eid}: it is {job.state}, not succeeded")
    return json.loads(store.read_eval_file(eid, "curves.json"))


def score_key(reference: str, grasp_set: str, request: dict) -> str:
    """The idempotency key of scoring stored set ``grasp_set`` against ``reference`` with ``request``'s options."""
    return f"score:{reference}:{grasp_set}:{json.dumps(request, sort_keys=True)}"


def _submit_or_rerun(ledger, store, reference: str, grasp_set: str, request: dict, key: str, console, max_reruns: int = 1000):
    """The benchmark job of ``key``: reused while queued, running or succeeded; a failed or cancelled one is run again.

    The ledger keeps an idempotency key on its first job for good, so a rerun takes the next key of the series
    ``key``, ``key#rerun1``, ``key#rerun2`` …: scoring again reuses the newest of them unless it failed too.
    """
    from scheduler.benchmarks import submit_benchmark

    last = None
    for n in range(max_reruns + 1):
        job, created = submit_benchmark(ledger, store, reference, grasp_set, request, idempotency_key=key if n == 0 else f"{key}#rerun{n}")
        if created and last is not None:
            console.print(
                f"grasp set {grasp_set}: its benchmark {last.job_id} {last.state} ({last.error}); scoring it again as {job.job_id}"
            )
        if created or job.state not in ("failed", "cancelled"):
            return job
        last = job
    raise SpecError(f"grasp set {grasp_set}: its last {max_reruns + 1} benchmarks against {reference} all failed; last: {job.error}")


def _wait_all(ledger, store, job_ids: list[str], console, args) -> float:
    """Run the dispatch loop until every job is finished and published; wall seconds."""
    import ray

    from scheduler.dispatch import Scheduler
    from scheduler.raycluster import connect_ray

    t0 = time.perf_counter()
    info = connect_ray(args.ray_address, num_workers=args.workers)
    console.print(
        f"[bold]graspgrid score[/]: {len(job_ids)} grasp set(s) vs reference {args.job} on Ray ({info['mode']}, {info['cpus']} CPUs)"
    )
    sched = Scheduler(ledger, store).start()
    try:
        total = sum(ledger.get_job(j).num_chunks for j in job_ids)
        with CommandProgress("score", total, quiet=args.quiet) as progress:
            while True:
                jobs = [ledger.get_job(j) for j in job_ids]
                progress.update(sum(j.chunks_done + j.chunks_failed for j in jobs), note=f"{sum(j.rows for j in jobs):,} grasps")
                if all(j.state not in ("queued", "running") and j.manifest_at is not None for j in jobs):
                    break
                time.sleep(0.2)
    finally:
        sched.stop()
        if info["mode"] == "embedded":
            ray.shutdown()
    return time.perf_counter() - t0


def run(args: argparse.Namespace) -> int:
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.io.grasp_set_store import put_grasp_set
    from graspgrid.io.results_store import ResultsStore
    from graspgrid.scoring.grasp_set_plot import write_report
    from graspgrid.scoring.metrics import omega_value
    from scheduler.benchmarks import finished_reference
    from scheduler.ledger import Ledger

    omega = omega_value(args.omega)
    request = {
        "chunk_samples": args.chunk_samples,
        "eps": [parse_eps(e, omega) for e in args.eps] if args.eps else None,
        "robust": None if args.robust_eps is None else {"eps": parse_eps(args.robust_eps, omega), "gamma": args.gamma},
        "omega": omega,
    }
    path = ledger_path(args)
    if not path.is_file():
        raise SpecError(f"no ledger at {path}: name the ledger that holds the reference job (--ledger) or its store (--store)")
    console = stderr_console(args.quiet)
    ledger, store = Ledger(str(path), owner=True), ResultsStore(args.store)
    try:
        ref = finished_reference(ledger, args.job)
        grid = GridSpec.from_dict(ref.spec["grid"])
        gripper = store.grippers.resolve(grid.gripper, grid.gripper_hash)
        sets = _read_sets(args, gripper)
        evaluations = [_evaluation_curves(ledger, store, e, args.job) for e in args.evaluation]
        jobs = []
        for gs in sets:
            meta, _ = put_grasp_set(store, gs, gripper=grid.gripper, gripper_hash=grid.gripper_hash)
            key = score_key(args.job, meta["id"], request)
            job = _submit_or_rerun(ledger, store, args.job, meta["id"], request, key, console)
            jobs.append((gs, meta, job))
        wall = _wait_all(ledger, store, [j.job_id for _, _, j in jobs], console, args) if jobs else 0.0
        results, failed = [], []
        for gs, meta, job in jobs:
            j = ledger.get_job(job.job_id)
            if j.state != "succeeded":
                failed.append({"grasp_set": meta["id"], "name": gs.name, "benchmark_id": j.job_id, "state": j.state, "error": j.error})
                continue
            results.append(json.loads(store.read_eval_file(j.job_id, "score.json")))
    finally:
        ledger.close()
    out: dict = {"reference_job_id": args.job, "seconds": round(wall, 3), "failed": failed, "grasp_sets": []}
    for r in results:
        keys = ("benchmark_id", "grasp_set", "label", "format", "grasps", "feasible", "feasible_share", "succeeded", "precision")
        out["grasp_sets"].append(
            {
                **{k: r[k] for k in keys},
                **{k: r[k] for k in ("cov1", "cov2", "cov3", "robust_cov1", "eps", "eps_mm_deg", "eps_source", "cpu_seconds")},
                "score": str(Path(store.job_dir(r["benchmark_id"])) / "evaluation" / "score.json"),
            }
        )
        console.print(
            f"{r['label']}: {r['grasps']:,} grasps, {100 * r['feasible_share']:.1f} % feasible, precision {r['precision']}, cov1 {r['cov1']}"
        )
    if args.report:
        reference = {
            "job_id": args.job,
            "object_id": ref.object_id,
            "step_m": grid.step,
            "so3_level": grid.so3_level,
            "gripper": grid.gripper,
        }
        doc = write_report(args.report, reference, [*results, *evaluations])
        out["report"] = {k: str(Path(args.report) / v) for k, v in doc["files"].items()}
        console.print(f"report: {out['report']['markdown']}")
    print_json(out)
    return 1 if failed else 0
