"""A measured projection of a full grid job (default: the paper's 5 mm / L = 3 grids of the YCB mug and scissors).

For each object: a seeded random ``--fraction`` of the grid's chunks (at least ``--min-chunks``) runs end to end
through the real scheduler — ledger, :class:`scheduler.dispatch.Scheduler`, an embedded local Ray of ``--workers``
one-CPU workers, the worker task, the results store — as a sampled job (:func:`scheduler.jobs.submit_job`'s
``chunk_subset``: the full job's spec and hashes, only the chosen chunks run). From the committed chunks'
manifests it extrapolates the full job (:func:`project`): feasible and held poses, CPU-seconds per phase and
result bytes, each a ratio estimate over the sampled chunks with its 95 % interval (the planner's
:func:`graspgrid.planner.ratio_total`: a chunk is a cluster of consecutive grasp ids, x = its poses).

CPU-seconds. Each chunk's manifest records the CPU-seconds of its compute (the worker thread's CPU: the filter and
the one-thread simulator run on it, so other users' load on a shared machine does not inflate it) and the wall
seconds of each phase (filter, simulation, write); the compute CPU is split over the phases in proportion to their
wall seconds. The convex decomposition is paid once per worker process (its cached time, from the planner's model
build) and is reported separately.

Planner. :func:`graspgrid.planner.estimate_job` plans the same spec (``--planner-budget-s`` CPU-s of sampling,
blocks of 1,024 ids drawn with the same seed); ``planner_ratio`` is planner / projection for each figure, and
``within_25pct`` says whether every ratio is in [0.75, 1.25].

Wall time on c cores (:func:`wall_times`) assumes c one-thread workers as fast per CPU-second as this machine's
(the CPU figures, not the shared machine's wall clock), chunks spread evenly (ceil(chunks / c) each, no
stragglers beyond that), each worker paying its setup (object, filter and MuJoCo model build; the decomposition
from the cache) once, plus the per-chunk overhead measured in the run (a task's wall seconds outside its compute:
store write, setup lookups), and a controller that commits at least the chunk rate it sustained in a measured run
of tiny chunks (:func:`dispatch_rate`); the predicted wall time is never below chunks / that rate.

The last line of the output is one JSON object::

    {"objects": {"025_mug": {"poses": ..., "chunks": ..., "sample": {...}, "feasible": {"estimate", "lo95", "hi95"},
     "held": {...}, "cpu_hours": {"filter": {...}, "simulation": {...}, "write": {...}, "total": {...},
     "decomposition_per_worker": ...}, "result_bytes": {...}, "planner": {...}, "planner_ratio": {...},
     "within_25pct": true, "wall_hours": {"1": {...}, "16": {...}, "256": {...}}, ...}, ...},
     "dispatch": {"chunks_per_s": ...}, "assumes": "...", ...}

Usage (needs the YCB meshes: ``../shared/data/ycb`` or ``GRASPGRID_YCB_DIR``)::

    python bench/projection.py [--objects 025_mug 037_scissors] [--fraction 0.005] [--seed 0] [--workers 2]
        [--planner-budget-s 40] [--step 0.005 --level 3 --chunk-size 131072] [--quick]

``--quick`` (a smoke test): 3 chunks per object, a 5 CPU-s planner budget, no dispatch-rate run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from graspgrid.planner import Interval, ratio_total

DEFAULT_OBJECTS = ("025_mug", "037_scissors")
CORES = (1, 16, 256)
ASSUMES = (
    "c one-thread workers as fast per CPU-second as this machine's; chunks spread evenly (ceil(chunks/c) each); "
    "each worker pays its setup once; plus the measured per-chunk overhead; a controller committing at least the "
    "measured chunk rate; no store-bandwidth or memory limit"
)


def sample_chunks(num_chunks: int, fraction: float, seed: int, minimum: int = 2) -> list[int]:
    """A seeded random ``fraction`` of the chunk numbers 0 .. num_chunks - 1 (at least ``minimum``), sorted."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    n = min(num_chunks, max(minimum, math.ceil(fraction * num_chunks)))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5CA1E]))
    return sorted(int(k) for k in rng.choice(num_chunks, n, replace=False))


def _iv(iv: Interval, scale: float = 1.0, digits: int = 1) -> dict:
    return Interval(iv.value * scale, iv.lo * scale, iv.hi * scale).to_dict(digits)


def project(chunks: list[dict], num_chunks: int, total_poses: int) -> dict:
    """The full job's totals from the committed manifests ``chunks`` (the ledger's entries, timings included)
    of a random subset of its ``num_chunks`` chunks (``total_poses`` poses): feasible, held, CPU-seconds per
    phase, result bytes (each a ratio estimate with a 95 % interval), and the run's per-worker setup and
    per-chunk overhead [s]."""
    if len(chunks) < 2:
        raise ValueError("a projection needs at least two committed chunks (an interval needs a spread)")
    x = np.array([c["poses"] for c in chunks], np.float64)
    feas = np.array([c["counts"].get("feasible", 0) for c in chunks], np.float64)
    held = np.array([c.get("sim_succeeded", 0) for c in chunks], np.float64)
    cpu = np.array([c["compute_cpu_seconds"] for c in chunks], np.float64)
    walls = np.array([[c["filter_seconds"], c["sim_seconds"], c["write_seconds"]] for c in chunks], np.float64)
    share = walls / np.maximum(walls.sum(axis=1, keepdims=True), 1e-12)  # each phase's share of the compute
    phase_cpu = share * cpu[:, None]

    def est(y, counts=True):
        return ratio_total(x, y, num_chunks, total_poses, counts=counts)

    cpu_s = {name: est(phase_cpu[:, i], counts=False) for i, name in enumerate(("filter", "simulation", "write"))}
    cpu_s["total"] = est(cpu, counts=False)
    first: dict[int, dict] = {}  # per worker process, the chunk that built its processor (the longest setup)
    for c in chunks:
        if c["pid"] not in first or c["setup_seconds"] > first[c["pid"]]["setup_seconds"]:
            first[c["pid"]] = c
    later = [c for c in chunks if first[c["pid"]] is not c]
    overhead = [c["seconds"] - c["compute_seconds"] for c in later] or [c["store_seconds"] for c in chunks]
    return {
        "feasible": est(feas),
        "held": est(held),
        "simulated": int(sum(c.get("simulated", 0) for c in chunks)),
        "cpu_seconds": cpu_s,
        "result_bytes": est(np.array([c["bytes"] for c in chunks], np.float64), counts=False),
        "setup_s_per_worker": float(max(c["setup_seconds"] for c in first.values())),
        "overhead_s_per_chunk": float(np.mean(overhead)),
        "wall_over_cpu": float(sum(c["compute_seconds"] for c in chunks) / max(cpu.sum(), 1e-12)),
    }


def wall_times(total_cpu: Interval, num_chunks: int, setup_s: float, overhead_s: float, chunks_per_s: float | None, cores=CORES) -> dict:
    """Predicted wall seconds (estimate and 95 % interval) of the whole job on each core count (module docstring)."""
    out = {}
    for c in cores:
        w = min(int(c), num_chunks)
        per_worker = math.ceil(num_chunks / w)

        def wall(cpu_total: float, w=w, per_worker=per_worker) -> float:
            t = setup_s + per_worker * (cpu_total / num_chunks + overhead_s)
            return max(t, num_chunks / chunks_per_s) if chunks_per_s else t

        out[str(c)] = Interval(wall(total_cpu.value), wall(total_cpu.lo), wall(total_cpu.hi))
    return out


def compare(proj: dict, planned: dict) -> dict:
    """planner / projection for each figure both give."""
    pairs = {
        "feasible": (planned["feasible"]["estimate"], proj["feasible"].value),
        "held": (planned.get("held", {}).get("estimate"), proj["held"].value),
        "cpu_filter": (planned["cpu_seconds"].get("filter"), proj["cpu_seconds"]["filter"].value),
        "cpu_simulation": (planned["cpu_seconds"].get("simulation"), proj["cpu_seconds"]["simulation"].value),
        "result_bytes": (planned.get("result_bytes"), proj["result_bytes"].value),
    }
    return {k: round(float(a) / float(b), 3) for k, (a, b) in pairs.items() if a is not None and b}


def pose_sample(obj, spec, plan, n_poses: int, max_simulated: int, seed: int) -> dict:
    """A third, independent estimate: a simple random sample of ``n_poses`` grid ids (uniform, without
    replacement), filtered, and a random ``max_simulated`` of its feasible poses simulated with the job's spec.

    Unlike chunks (131,072 consecutive ids: a few orientations each) and the planner's 1,024-id blocks (one
    orientation each), these poses are independent draws, so the shares have plain binomial (Wilson) 95 %
    intervals whatever the clustering of feasibility and holding by orientation (a grid sampled whole has an
    exact feasible count). The held total's interval is the product of the feasible and held-share intervals'
    ends (conservative). CPU-s per simulated grasp: mean over the simulated grasps (one thread; process time)."""
    from scipy.stats import binomtest

    from graspgrid.filtering import Outcome, make_filter
    from graspgrid.geometry.transforms import poses_to_matrices
    from graspgrid.simulation.rollout import GraspSimulator

    def share(k: int, n: int, whole: bool = False) -> Interval:
        if whole:
            return Interval(k / n, k / n, k / n)
        ci = binomtest(k, n).proportion_ci(method="wilson")
        return Interval(k / n, float(ci.low), float(ci.high))

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5A5]))
    ids = np.sort(rng.choice(plan.total, size=min(n_poses, plan.total), replace=False)).astype(np.int64)
    _, pos, q = plan.poses(ids)
    flt = make_filter(obj, spec.grid.gripper_description(), poses="scattered")  # independent poses: no grid machinery
    c0 = time.process_time()
    feas = np.flatnonzero(np.asarray(flt.classify(pos, q)) == Outcome.FEASIBLE)
    filter_cpu = time.process_time() - c0
    pick = rng.permutation(feas)[:max_simulated]  # a random subsample of the feasible poses
    with GraspSimulator(obj, spec.simulation, nthread=1) as sim:
        c0 = time.process_time()
        res = sim.simulate(poses_to_matrices(pos[pick], q[pick]))
        sim_cpu = time.process_time() - c0
    n, k, m, h = len(ids), len(feas), len(pick), int(res.succeeded)
    total = plan.total
    f = share(k, n, whole=n == total)
    out = {
        "poses": n,
        "feasible": k,
        "simulated": m,
        "held": h,
        "feasible_share": f.to_dict(5),
        "feasible_total": Interval(total * f.value, total * f.lo, total * f.hi).to_dict(0),
        "filter_poses_per_cpu_s": round(n / filter_cpu, 1) if filter_cpu else None,
    }
    if m:
        s = share(h, m)
        out["held_share_of_feasible"] = s.to_dict(4)
        out["held_total"] = Interval(total * f.value * s.value, total * f.lo * s.lo, total * f.hi * s.hi).to_dict(0)
        out["grasps_per_cpu_s"] = round(m / sim_cpu, 1)
        out["cpu_hours_simulation"] = round(total * f.value * sim_cpu / m / 3600, 2)
    return out


def submit(ledger, spec, subset: list[int] | None, grippers):
    """Enqueue ``spec`` (only the chunks ``subset``; all with None); the job row."""
    from scheduler.jobs import submit_job

    # keyed by the request: run again on the same --store, the job resumes (committed chunks are not rerun)
    key = f"projection-{spec.request_hash()[:24]}-{len(subset) if subset else 'all'}-{hash_ids(subset)}"
    return submit_job(ledger, spec, grippers=grippers, chunk_subset=subset, idempotency_key=key)[0]


def finish(sched, ledger, job, timeout: float) -> tuple[list[dict], object]:
    """Wait for ``job``; (its committed manifests, its final row). RuntimeError unless it succeeded."""
    j = sched.wait_job(job.job_id, timeout=timeout, poll_s=0.5)
    if j.state != "succeeded":
        raise RuntimeError(f"job {j.job_id} ended {j.state}: {j.error}")
    return ledger.committed(j.job_id), j


def run_job(sched, ledger, store, spec, subset: list[int] | None, grippers, timeout: float) -> tuple[list[dict], float, object]:
    """Submit ``spec`` and wait; (committed manifests, wall s, job row)."""
    t0 = time.perf_counter()
    job = submit(ledger, spec, subset, grippers)
    sched.wake()
    chunks, j = finish(sched, ledger, job, timeout)
    return chunks, time.perf_counter() - t0, j


def hash_ids(ids: list[int] | None) -> str:
    import hashlib

    return hashlib.sha256(",".join(map(str, ids or [])).encode()).hexdigest()[:16]


def dispatch_rate(sched, ledger, store) -> dict:
    """Chunks per second the scheduler sustained on a filter-only job of tiny chunks (built-in box, 2 cm / L = 0,
    64 poses a chunk): every chunk's full round trip (claim, Ray task, store write, ledger commit)."""
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.grippers.resolver import BUILTIN_GRIPPERS
    from graspgrid.job_spec import GridJobSpec
    from graspgrid.objects.catalog import resolve_object
    from scheduler.jobs import register_object

    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    spec = GridJobSpec(box.object_id, GridSpec(step=0.02, so3_level=0, chunk_size=64))
    chunks, wall, _ = run_job(sched, ledger, store, spec, None, BUILTIN_GRIPPERS, timeout=600)
    return {"chunks": len(chunks), "wall_s": round(wall, 2), "chunks_per_s": round(len(chunks) / wall, 1)}


def project_object(name: str, args, sched, ledger, store) -> dict:
    from graspgrid.geometry.grid import GridPlan, GridSpec
    from graspgrid.grippers.resolver import BUILTIN_GRIPPERS
    from graspgrid.job_spec import GridJobSpec
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.planner import estimate_job
    from graspgrid.simulation.decomposition import decompose
    from graspgrid.simulation.spec import SimulationSpec
    from scheduler.jobs import register_object

    obj = resolve_object(name if ":" in name else f"ycb:{name}")
    grid = GridSpec.for_gripper(args.gripper, BUILTIN_GRIPPERS, step=args.step, so3_level=args.level, chunk_size=args.chunk_size)
    spec = GridJobSpec(obj.object_id, grid, SimulationSpec(gripper=grid.gripper, density=obj.mass_properties.density))  # as `graspgrid run`
    plan = GridPlan.build(obj.bounds, grid, grid.gripper_description(BUILTIN_GRIPPERS))
    n, total = plan.num_chunks, plan.total
    subset = sample_chunks(n, args.fraction, args.seed, minimum=args.min_chunks)
    register_object(ledger, store, obj)
    # The convex decomposition first, once, into the cache the workers and the planner read: on a cold cache the
    # planner would otherwise spend its CPU budget decomposing (the mug: ~75 CPU-s) and sample only MIN_BLOCKS,
    # and every worker would decompose too. A cluster decomposes an object once as well.
    c0 = time.process_time()
    decomp = decompose(obj.mesh, spec.simulation.decomposition)
    decomposition = {"cpu_s": round(time.process_time() - c0, 1), "cached": decomp.cached, "seconds": round(decomp.seconds, 1)}
    t0 = time.perf_counter()
    job = submit(ledger, spec, subset, BUILTIN_GRIPPERS)  # the workers run it while this process plans
    sched.wake()
    print(
        f"{name}: {total:,} poses in {n:,} chunks; running {len(subset)} ({100 * len(subset) / n:.2f} %) through the scheduler "
        f"(job {job.job_id}) and planning ({args.planner_budget_s:g} CPU-s) ...",
        file=sys.stderr,
        flush=True,
    )
    t1 = time.perf_counter()
    planned = estimate_job(obj, spec, budget_s=args.planner_budget_s, seed=args.seed, cores=CORES, plan=plan)
    plan_wall = time.perf_counter() - t1
    chunks, job = finish(sched, ledger, job, args.timeout_s)
    srs = pose_sample(obj, spec, plan, args.pose_sample, args.pose_sample_sims, args.seed) if args.pose_sample else None
    wall = time.perf_counter() - t0
    proj = project(chunks, n, total)
    dec = float(planned["cpu_seconds"].get("decomposition_per_worker", 0.0))
    walls = wall_times(proj["cpu_seconds"]["total"], n, proj["setup_s_per_worker"], proj["overhead_s_per_chunk"], args.chunks_per_s)
    ratios = compare(proj, planned)
    hours = {k: _iv(v, 1 / 3600, 3) for k, v in proj["cpu_seconds"].items()}
    cpu_total = proj["cpu_seconds"]["total"].value
    out = {
        "object_id": obj.object_id,
        "grid_hash": grid.content_hash(),
        "poses": total,
        "chunks": n,
        "sample": {
            "chunks": len(subset),
            "fraction": round(len(subset) / n, 5),
            "seed": args.seed,
            "poses": int(job.poses_done),
            "feasible": int(job.feasible),
            "simulated": int(job.simulated),
            "held": int(job.sim_succeeded),
            "cpu_s": round(sum(c["compute_cpu_seconds"] for c in chunks), 1),
            "wall_s": round(wall, 1),
            "workers": args.workers,
            "chunk_ids": subset,
        },
        "feasible": proj["feasible"].to_dict(0),
        "held": proj["held"].to_dict(0),
        "cpu_hours": {**hours, "decomposition_per_worker": round(dec / 3600, 4)},
        "decomposition": decomposition,
        "result_bytes": proj["result_bytes"].to_dict(0),
        "rates": {
            "poses_per_cpu_s": round(total / proj["cpu_seconds"]["filter"].value, 1),
            "grasps_per_cpu_s": round(proj["feasible"].value / proj["cpu_seconds"]["simulation"].value, 1),
            "cpu_us_per_pose": round(1e6 * cpu_total / total, 3),
            "cpu_ms_per_simulated_grasp": round(1e3 * proj["cpu_seconds"]["simulation"].value / proj["feasible"].value, 3),
        },
        "run": {
            "setup_s_per_worker": round(proj["setup_s_per_worker"], 2),
            "overhead_s_per_chunk": round(proj["overhead_s_per_chunk"], 3),
            "wall_over_cpu": round(proj["wall_over_cpu"], 3),
        },
        "wall_hours": {c: _iv(v, 1 / 3600, 3) for c, v in walls.items()},
        "planner": {k: planned[k] for k in ("sample", "feasible", "held", "cpu_seconds", "result_bytes", "wall_s") if k in planned},
        "planner_wall_s": round(plan_wall, 1),
        "planner_ratio": ratios,
        "within_25pct": bool(ratios) and all(0.75 <= r <= 1.25 for r in ratios.values()),
    }
    if srs is not None:
        out["pose_sample"] = srs
        pairs = {"feasible": srs["feasible_total"]["estimate"], "held": srs.get("held_total", {}).get("estimate")}
        pairs["cpu_simulation"] = srs.get("cpu_hours_simulation")
        mine = {"feasible": proj["feasible"].value, "held": proj["held"].value, "cpu_simulation": hours["simulation"]["estimate"]}
        out["pose_sample_over_projection"] = {k: round(v / mine[k], 3) for k, v in pairs.items() if v is not None and mine[k]}
        theirs = {"feasible": planned["feasible"]["estimate"], "held": planned.get("held", {}).get("estimate")}
        out["planner_over_pose_sample"] = {k: round(theirs[k] / pairs[k], 3) for k in theirs if theirs[k] is not None and pairs[k]}
    print(
        f"{name}: feasible {proj['feasible'].value:,.0f} [{proj['feasible'].lo:,.0f}, {proj['feasible'].hi:,.0f}], "
        f"held {proj['held'].value:,.0f}, CPU {cpu_total / 3600:.1f} h "
        f"(filter {hours['filter']['estimate']} h, simulation {hours['simulation']['estimate']} h), "
        f"{proj['result_bytes'].value / 1e9:.2f} GB; planner / projection {ratios}; "
        f"wall h on 1/16/256 cores: {', '.join(str(out['wall_hours'][str(c)]['estimate']) for c in CORES)}",
        file=sys.stderr,
        flush=True,
    )
    print(json.dumps({name: out}, sort_keys=True), file=sys.stderr, flush=True)  # kept if a later object fails
    return out


def main(argv: list[str] | None = None) -> int:
    from graspgrid.geometry.grid import DEFAULT_CHUNK_SIZE
    from graspgrid.grippers.description import DEFAULT_GRIPPER

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--objects", nargs="+", default=list(DEFAULT_OBJECTS), help="YCB names or object refs (builtin:box)")
    p.add_argument("--fraction", type=float, default=0.005, help="share of each grid's chunks to run (default 0.005)")
    p.add_argument("--min-chunks", type=int, default=2, help="run at least this many chunks per object (default 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2, help="one-CPU Ray workers of the embedded local Ray (default 2)")
    p.add_argument("--planner-budget-s", type=float, default=40.0, help="CPU-s of the planner's sampling (default 40)")
    p.add_argument("--step", type=float, default=0.005)
    p.add_argument("--level", type=int, default=3)
    p.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE)
    p.add_argument("--gripper", default=DEFAULT_GRIPPER)
    p.add_argument("--timeout-s", type=float, default=7200.0, help="give up on an object's sampled job after this (default 2 h)")
    p.add_argument("--quick", action="store_true", help="smoke test: 3 chunks per object, 5 CPU-s planner, no dispatch-rate run")
    p.add_argument("--chunks-per-s", type=float, default=None, help="the controller's chunk rate, measured before (skips its run)")
    p.add_argument("--pose-sample", type=int, default=300_000, help="ids of the independent simple random sample (0: none)")
    p.add_argument("--pose-sample-sims", type=int, default=3000, help="of its feasible poses, simulate at most this many")
    p.add_argument("--store", type=Path, default=None, help="results store and ledger directory (default: a temporary one)")
    args = p.parse_args(argv)
    if args.pose_sample < 0 or args.pose_sample_sims < 0:
        p.error("--pose-sample and --pose-sample-sims must be >= 0")
    if args.quick:
        args.fraction, args.min_chunks, args.planner_budget_s = 1e-9, 3, 5.0
        args.pose_sample, args.pose_sample_sims = min(args.pose_sample, 20_000), min(args.pose_sample_sims, 200)
    # Ray starts its workers at nice 15: beside the other users of a shared machine they would get a few per cent
    # of a core. CPU-seconds are measured per thread either way; this keeps the run's wall time reasonable.
    os.environ.setdefault("RAY_worker_niceness", "0")
    os.environ.setdefault("RAY_memory_monitor_refresh_ms", "0")
    import ray

    from graspgrid.io.results_store import ResultsStore
    from scheduler.dispatch import Scheduler
    from scheduler.ledger import Ledger
    from scheduler.raycluster import connect_ray

    tmp = tempfile.TemporaryDirectory(prefix="graspgrid-projection-") if args.store is None else None
    root = Path(tmp.name) if tmp else args.store
    root.mkdir(parents=True, exist_ok=True)
    ledger = Ledger(str(root / "ledger.sqlite"), owner=True)
    store = ResultsStore(root / "store")
    info = connect_ray(None, num_workers=args.workers)
    sched = Scheduler(ledger, store).start()
    t0 = time.perf_counter()
    try:
        if args.chunks_per_s is not None:  # measured before (the figure a run printed)
            dispatch = {"chunks_per_s": args.chunks_per_s, "given": True}
        else:
            dispatch = None if args.quick else dispatch_rate(sched, ledger, store)
            args.chunks_per_s = dispatch["chunks_per_s"] if dispatch else None
        if dispatch and "chunks" in dispatch:
            print(f"controller: {dispatch['chunks_per_s']} chunks/s on tiny chunks ({dispatch['chunks']} chunks)", file=sys.stderr)
        objects = {name: project_object(name, args, sched, ledger, store) for name in args.objects}
    finally:
        sched.stop()
        ray.shutdown()
        ledger.close()
        if tmp:
            tmp.cleanup()
    grid = {"step": args.step, "so3_level": args.level, "chunk_size": args.chunk_size, "gripper": args.gripper}
    summary = {"objects": objects, "grid": grid, "dispatch": dispatch, "ray": info, "assumes": ASSUMES}
    summary.update(seconds=round(time.perf_counter() - t0, 1), quick=bool(args.quick))
    print(json.dumps(summary, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
