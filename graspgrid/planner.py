"""What a grid job will cost before it runs: exact size, then feasible / held counts, CPU-seconds per phase,
result bytes and wall time estimated from a seeded random sample of the grid, filtered and simulated for real.

Sampling. The grid's ids are cut into blocks of :data:`BLOCK` consecutive ids (consecutive ids share an
orientation, so a block is filtered the way a chunk is, certificates and all, and the measured rates are a
chunk's). Blocks are drawn without replacement in a seeded random order and processed one after another
until the CPU budget is spent (at least :data:`MIN_BLOCKS`, every block if the grid is that small). Each
block's feasible poses are simulated with the job's spec, so a block gives (poses, feasible, held) exactly.

Estimates. Totals are ratio estimates of a cluster sample: ``total = N * sum(y) / sum(x)`` over the sampled
blocks (x poses, y feasible or held), with the 95 % interval of Cochran's ratio-estimator variance and
Student's t on n - 1 degrees of freedom (finite-population corrected: a grid sampled whole has an interval
of zero width). CPU-seconds are the sample's rates (process time, one thread) times the estimated counts:
filtering per pose, simulation per simulated grasp; the convex decomposition is paid once per worker process
(its measured time, or the time recorded with a cached result). Bytes: the sampled rows written as one chunk
file give bytes per row, plus one empty file's bytes per chunk. Wall time on ``c`` cores assumes chunks are
spread evenly over ``min(c, chunks)`` worker processes, each paying the decomposition once, and no other
overhead (scheduling, store latency): a lower bound a real cluster approaches with many chunks per worker.
"""

from __future__ import annotations

import itertools
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.filtering import Outcome, make_filter
from graspgrid.geometry.grid import Chunk, GridPlan
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver
from graspgrid.io.chunkio import write_chunk
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.mesh import GraspObject

BLOCK = 1024  # consecutive grasp ids per sampled block
MIN_BLOCKS = 8  # sampled at least (or every block), whatever the budget: an interval needs a few
MAX_BUDGET_S = 3600.0
MAX_CORES = 1_000_000
DEFAULT_CORES = (1, 2, 16, 256)


@dataclass(frozen=True)
class Interval:
    """An estimate with its 95 % interval (``lo`` <= ``value`` <= ``hi``)."""

    value: float
    lo: float
    hi: float

    def to_dict(self, digits: int = 1) -> dict:
        return {"estimate": round(self.value, digits), "lo95": round(self.lo, digits), "hi95": round(self.hi, digits)}


def ratio_total(x: np.ndarray, y: np.ndarray, population_blocks: int, population_x: int, *, counts: bool = True) -> Interval:
    """Total of ``y`` over a population of ``population_blocks`` blocks holding ``population_x`` units, from the
    sampled blocks' (x, y) (Cochran 1977, 6.9: ratio estimator of a cluster sample; 95 %, Student's t).

    ``counts``: ``y`` counts some of a block's ``x`` units (feasible poses), so the interval is clipped to
    [0, population_x]; False for another per-block total (CPU-seconds, bytes), clipped at 0 only (and
    infinite above with fewer than two blocks)."""
    from scipy.stats import t as student_t

    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    n = len(x)
    r = y.sum() / x.sum()
    total = population_x * r
    top = float(population_x) if counts else math.inf
    if n >= population_blocks or n < 2:  # the whole grid (exact), or no spread to measure
        return Interval(total, total, total) if n >= population_blocks else Interval(total, 0.0, top)
    s2 = np.sum((y - r * x) ** 2) / (n - 1)
    var_r = (1 - n / population_blocks) * s2 / (n * x.mean() ** 2)
    half = student_t.ppf(0.975, n - 1) * math.sqrt(var_r) * population_x
    return Interval(total, max(0.0, total - half), min(top, total + half))


def check_plan_inputs(budget_s: float, cores: tuple[int, ...]) -> None:
    """SpecError naming ``budget_s`` or ``cores`` for a value a plan cannot use."""
    if isinstance(budget_s, bool) or not isinstance(budget_s, (int, float)) or not 0 < budget_s <= MAX_BUDGET_S:
        raise SpecError(f"budget_s must be in (0, {MAX_BUDGET_S:g}] seconds, got {budget_s!r}")
    if not cores or any(isinstance(c, bool) or not isinstance(c, int) or not 1 <= c <= MAX_CORES for c in cores):
        raise SpecError(f"cores must be integers in [1, {MAX_CORES:,}], got {list(cores)!r}")


def estimate_job(
    obj: GraspObject,
    spec: GridJobSpec,
    *,
    budget_s: float = 30.0,
    seed: int = 0,
    cores: tuple[int, ...] = DEFAULT_CORES,
    grippers: GripperResolver = BUILTIN_GRIPPERS,
    plan: GridPlan | None = None,
    sim_cache_dir=None,
    max_blocks: int | None = None,
) -> dict:
    """The plan of job ``spec`` on ``obj`` (module docstring): one JSON-ready dict.

    ``budget_s`` bounds the CPU time spent sampling (process time of this thread; the model build
    counts too); ``cores`` are the core counts to give wall times for. ``plan``: the grid plan if the
    caller has built it (after its size limit check). ``max_blocks`` caps the sample whatever the budget
    (a sample that does not depend on the machine's speed). SpecError for a bad budget or core count.
    """
    check_plan_inputs(budget_s, cores)
    gripper = spec.grid.gripper_description(grippers)
    plan = plan or GridPlan.build(obj.bounds, spec.grid, gripper)
    total, num_chunks = plan.total, plan.num_chunks
    out: dict = {"object_id": spec.object_id, "grid_hash": spec.grid.content_hash(), "poses": total, "chunks": num_chunks}
    out["simulate"] = spec.simulation is not None
    if total == 0:
        return {**out, "sample": {"blocks": 0, "poses": 0}, "feasible": Interval(0, 0, 0).to_dict(), "cpu_seconds": {}}
    c_start = time.process_time()
    flt = make_filter(obj, gripper)
    simulator, decomposition_s = None, 0.0
    if spec.simulation is not None:
        from graspgrid.simulation.rollout import GraspSimulator

        simulator = GraspSimulator(obj, spec.simulation, nthread=1, cache_dir=sim_cache_dir, gripper=gripper)
        dec = simulator.gm.decomposition
        decomposition_s = float(dec.seconds) if dec.cached else time.process_time() - c_start
    setup_s = time.process_time() - c_start
    blocks = -(-total // BLOCK)
    order = np.random.default_rng(np.random.SeedSequence([int(seed), 0x91A2])).permutation(blocks)
    xs: list[int] = []
    feas_n: list[int] = []
    held_n: list[int] = []
    parts: list[tuple] = []
    filter_s = sim_s = 0.0
    simulated = 0
    try:
        for b in order:
            if len(xs) >= MIN_BLOCKS and time.process_time() - c_start >= budget_s:
                break
            if max_blocks is not None and len(xs) >= max_blocks:
                break
            ids = np.arange(int(b) * BLOCK, min((int(b) + 1) * BLOCK, total), dtype=np.int64)
            o, pos, q = plan.poses(ids)
            t0 = time.process_time()
            outcomes = np.asarray(flt.classify(pos, q))
            filter_s += time.process_time() - t0
            feas = outcomes == Outcome.FEASIBLE
            held = 0
            cols = None
            if simulator is not None and feas.any():
                t0 = time.process_time()
                res = simulator.simulate(poses_to_matrices(pos[feas], q[feas]))
                sim_s += time.process_time() - t0
                simulated += len(res)
                held = int(res.succeeded)
                cols = res.columns()
            xs.append(len(ids))
            feas_n.append(int(feas.sum()))
            held_n.append(held)
            parts.append((ids, o, pos, q, outcomes, cols))
    finally:
        if simulator is not None:
            simulator.close()
    x = np.asarray(xs)
    sampled = int(x.sum())
    feasible = ratio_total(x, np.asarray(feas_n), blocks, total)
    out["sample"] = {"blocks": len(xs), "of_blocks": blocks, "block_size": BLOCK, "poses": sampled, "seed": int(seed)}
    out["sample"].update(feasible=int(sum(feas_n)), simulated=simulated, held=int(sum(held_n)))
    out["feasible"] = feasible.to_dict()
    filter_rate = filter_s / sampled  # CPU-s per pose
    cpu = {"filter": filter_rate * total, "decomposition_per_worker": decomposition_s}
    if simulator is not None:
        out["held"] = ratio_total(x, np.asarray(held_n), blocks, total).to_dict()
        sim_rate = sim_s / simulated if simulated else 0.0  # CPU-s per simulated grasp
        cpu["simulation"] = sim_rate * feasible.value
        out["rates"] = {"poses_per_cpu_s": round(1 / filter_rate, 1) if filter_rate else None}
        out["rates"]["grasps_per_cpu_s"] = round(1 / sim_rate, 1) if sim_rate else None
    else:
        out["rates"] = {"poses_per_cpu_s": round(1 / filter_rate, 1) if filter_rate else None}
    out["cpu_seconds"] = {k: round(v, 3) for k, v in cpu.items()}
    per_row, per_file = _bytes_per_row(spec, parts, simulator is not None and spec.simulation is not None)
    rows = feasible.value if not spec.include_rejected else float(total)
    out["result_bytes"] = int(round(rows * per_row + num_chunks * per_file))
    work = cpu["filter"] + cpu.get("simulation", 0.0)
    out["wall_s"] = {str(c): round(work / min(c, num_chunks) + decomposition_s, 1) for c in sorted(set(cores))}
    out["planner"] = {"cpu_s": round(time.process_time() - c_start, 3), "setup_cpu_s": round(setup_s, 3), "budget_s": budget_s}
    out["assumes"] = (
        "chunks spread evenly over min(cores, chunks) one-thread workers, each decomposing once; no scheduling or store overhead"
    )
    return out


def _bytes_per_row(spec: GridJobSpec, parts: list, simulated: bool) -> tuple[float, float]:
    """(bytes per row, bytes of an empty chunk file) of the chunk files the job would write, measured by
    writing the sampled rows as one chunk file and an empty one."""
    ids = np.concatenate([p[0] for p in parts])
    chunk = Chunk(
        index=0,
        ids=ids,
        orientation=np.concatenate([p[1] for p in parts]),
        positions=np.concatenate([p[2] for p in parts]),
        quats=np.concatenate([p[3] for p in parts]),
    )
    outcomes = np.concatenate([p[4] for p in parts])
    sim_spec = spec.simulation.to_dict() if simulated and spec.simulation is not None else None
    cols = None
    if sim_spec is not None:
        keys = next((p[5].keys() for p in parts if p[5] is not None), None)
        cols = (
            {k: list(itertools.chain.from_iterable(p[5][k] for p in parts if p[5] is not None)) for k in keys} if keys is not None else None
        )
        if cols is None:
            sim_spec = None
    empty = Chunk(index=0, ids=ids[:0], orientation=chunk.orientation[:0], positions=chunk.positions[:0], quats=chunk.quats[:0])
    with tempfile.TemporaryDirectory(prefix="graspgrid-plan-") as tmp:
        rows = int(len(ids) if spec.include_rejected else (outcomes == Outcome.FEASIBLE).sum())
        full = write_chunk(
            Path(tmp) / "a",
            spec.object_id,
            spec.grid,
            chunk,
            outcomes,
            include_rejected=spec.include_rejected,
            sim_columns=cols,
            simulation_spec=sim_spec,
        )
        none = write_chunk(Path(tmp) / "b", spec.object_id, spec.grid, empty, outcomes[:0], include_rejected=spec.include_rejected)
        per_file = float(none.stat().st_size)
        per_row = max(0.0, full.stat().st_size - per_file) / rows if rows else 0.0
    return per_row, per_file
