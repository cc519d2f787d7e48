"""Scoring an external grasp set against a dense reference (the core of a benchmark job; no Ray here).

Two pure steps, as for sampler evaluations (:mod:`graspgrid.scoring.evaluation`), so the same
code runs in one process and chunked on the workers (``workers/benchmark_task.py``):

1. :func:`check_grasp_chunk` checks one chunk of hand poses (N,4,4) [m] (ACRONYM hand frame in
   the object frame) with the reference's gripper filter: a pose in collision or with an empty
   closing region is *infeasible*, a failure counted apart; the feasible ones are simulated with
   the reference's simulation spec. :func:`grasp_chunk_table` writes the result in the chunk
   schema (every grasp a row, ``grasp_id`` its index in the set, the simulation columns filled for
   feasible rows) with no timings in it, so a chunk run twice gives the same bytes.
2. :func:`score_grasp_set` scores the whole set against the reference's successful grasps R:

   * ``precision`` = successes / all grasps (infeasible ones count as failures), beside the
     share of feasible grasps and the precision of the feasible ones;
   * ``cov1`` per ε of the *feasible* grasps (what a built-in sampler's evaluation covers with
     its feasible samples, so the two compare side by side), and ``cov1_successful`` of the
     grasps that held the object; cov2, cov3 (exact, uncapped distances); the same against the
     robust set robust_{ε,γ}(R) (:mod:`graspgrid.scoring.robustness`);
   * curves over the first n grasps in the set's order at log-spaced n (Fig. 4 style), and, when
     the set carries scores, ``top_k``: precision and cov1 of the k best-scored grasps (score
     descending, ties in set order) for k on a log scale;
   * the reference grasps farthest from the feasible grasps ("missed").

ρ and ε in rad under the spec's ω [rad/m] (:mod:`graspgrid.scoring.metrics`).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from graspgrid.errors import SpecError
from graspgrid.filtering.exact import OUTCOME_NAMES, Outcome
from graspgrid.scoring.benchmark_spec import BenchmarkSpec
from graspgrid.scoring.evaluation import json_safe, log_checkpoints
from graspgrid.scoring.metrics import PoseIndex, cov1, cov2_from_distances, cov3_from_distances, missed_grasps, rho_unit, to_mm_deg
from graspgrid.scoring.reference import ReferenceSet


@dataclass
class GraspChunk:
    """One checked chunk: positions (n,3) [m], quats (n,4) w,x,y,z, outcomes (n,) uint8 (:class:`Outcome`).

    success (n,) bool (False for infeasible grasps) and sim_columns (one value per feasible grasp)
    when simulated, else None. cpu_seconds: process CPU of filter + simulation.
    """

    positions: np.ndarray
    quats: np.ndarray
    outcomes: np.ndarray
    cpu_seconds: float
    filter_cpu_seconds: float
    success: np.ndarray | None = None
    sim_columns: dict | None = None


def check_grasp_chunk(poses: np.ndarray, *, feasibility, simulator=None) -> GraspChunk:
    """Filter (N,4,4) hand poses with ``feasibility`` (the reference gripper's filter) and simulate the feasible ones.

    The simulator gets the poses as given (not rebuilt from quaternions), so a reference grasp
    fed back in is simulated on exactly its own pose.
    """
    from graspgrid.geometry.transforms import matrices_to_poses

    c0 = time.process_time()
    T = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    try:
        p, q = matrices_to_poses(T)
    except ValueError as e:
        raise SpecError(f"poses: {e}") from None
    outcomes = np.asarray(feasibility.classify(p, q), np.uint8) if len(T) else np.zeros(0, np.uint8)
    c1 = time.process_time()
    success = cols = None
    if simulator is not None:
        feas = outcomes == Outcome.FEASIBLE
        success = np.zeros(len(T), bool)
        if feas.any():
            res = simulator.simulate(T[feas])
            success[feas] = np.asarray(res.object_in_gripper, bool)
            cols = res.columns()
        else:
            from graspgrid.io.chunkio import SIM_COLUMNS

            cols = {c: [] for c in SIM_COLUMNS}
    return GraspChunk(p, q, outcomes, time.process_time() - c0, c1 - c0, success, cols)


def grasp_chunk_table(chunk: GraspChunk, start: int, meta: dict) -> pa.Table:
    """The checked chunk in the chunk schema: one row per grasp, ``grasp_id`` = start + row (its index in the set).

    ``meta`` (JSON-able, no timings) goes into the file metadata as ``graspgrid.benchmark``.
    """
    from graspgrid.io.chunkio import CHUNK_SCHEMA, with_sim_columns

    n = len(chunk.positions)
    names = np.asarray(OUTCOME_NAMES, dtype=object)
    cols = {
        "grasp_id": np.arange(start, start + n, dtype=np.int64),
        "orientation_index": np.full(n, -1, np.int32),
        **{c: chunk.positions[:, i] for i, c in enumerate(("position_x", "position_y", "position_z"))},
        **{c: chunk.quats[:, i] for i, c in enumerate(("quat_w", "quat_x", "quat_y", "quat_z"))},
        "outcome": names[chunk.outcomes].tolist(),
    }
    arrays = [pa.array(cols[f.name], f.type) if f.name in cols else pa.nulls(n, f.type) for f in CHUNK_SCHEMA]
    table = pa.Table.from_arrays(arrays, schema=CHUNK_SCHEMA)
    if chunk.sim_columns is not None:
        table = with_sim_columns(table, chunk.sim_columns)
    return table.replace_schema_metadata(
        {
            b"graspgrid.benchmark": json.dumps(meta, sort_keys=True).encode(),
            b"graspgrid.units": b'"m, rad; quaternions w,x,y,z; hand pose (ACRONYM frame) in the object frame"',
        }
    )


def chunk_from_table(table: pa.Table, simulated: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """(positions, quats, outcomes uint8, success or None) of a stored benchmark chunk table."""
    from graspgrid.io.poses_io import table_poses

    p, q = table_poses(table)
    lookup = {name: i for i, name in enumerate(OUTCOME_NAMES)}
    outcomes = np.array([lookup[o] for o in table.column("outcome").to_pylist()], np.uint8)
    success = None
    if simulated:
        held = np.asarray(table.column("object_in_gripper").to_pylist(), dtype=object)
        success = held == True  # noqa: E712 - nulls (infeasible rows) are failures
    return p, q, outcomes, success


@dataclass
class GraspSetScore:
    """What :func:`score_grasp_set` returns; :meth:`to_dict` is strict JSON (NaN -> null)."""

    summary: dict
    curves: dict
    top_k: dict | None
    missed: list[dict]

    def to_dict(self) -> dict:
        return json_safe({**self.summary, "curves": self.curves, "top_k": self.top_k, "missed": self.missed})


def _keys(eps) -> list[str]:
    return [f"{e:.6g}" for e in eps]


def _cov_at(idx: PoseIndex, P: np.ndarray, Q: np.ndarray, eps: list[float], exact: bool) -> tuple[list[float], np.ndarray]:
    """cov1 per ε of the indexed poses against (P, Q), and the distances (exact and uncapped when ``exact``)."""
    if exact:
        d, _ = idx.nearest(P, Q)
    else:
        d, _ = idx.nearest(P, Q, max_distance=max(eps), thresholds=eps)
    return [float(v) for v in np.atleast_1d(cov1(d, eps))], d


def _curve(order, feasible, success, refs, eps, checkpoints, omega, workers) -> dict:
    """cov1 per ε (feasible grasps among the first n in ``order``) and precision at log-spaced n."""
    cps = log_checkpoints(len(order), checkpoints)
    out: dict = {"n": cps, "cov1": {k: [] for k in _keys(eps)}, "precision": [] if success is not None else None, "feasible": []}
    P, Q = refs
    pos, quat, feas = feasible
    feas_mask = np.zeros(len(order), bool)
    feas_mask[feas] = True
    for c in cps:
        first = order[:c]
        keep = first[feas_mask[first]]
        idx = PoseIndex(pos[keep], quat[keep], omega=omega, workers=workers)
        vals, _ = _cov_at(idx, P, Q, eps, exact=False)
        for k, v in zip(_keys(eps), vals):
            out["cov1"][k].append(v)
        out["feasible"].append(int(len(keep)))
        if success is not None:
            out["precision"].append(float(success[first].mean()))
    return out


def score_grasp_set(
    reference: ReferenceSet,
    positions: np.ndarray,
    quats: np.ndarray,
    outcomes: np.ndarray,
    success: np.ndarray | None,
    spec: BenchmarkSpec,
    *,
    scores: np.ndarray | None = None,
    cpu_seconds: float = 0.0,
    workers: int = -1,
) -> GraspSetScore:
    """Score a checked grasp set (positions (N,3) [m], quats (N,4), outcomes (N,), success (N,) or None) against R.

    ``spec`` must have explicit ``eps`` and ``robust`` (:meth:`BenchmarkSpec.with_reference_eps`).
    ``scores`` (N,) ranks the grasps for the top-k curves. See the module docstring.
    """
    if spec.eps is None or spec.robust is None:
        raise SpecError("score_grasp_set needs explicit eps and robust (BenchmarkSpec.with_reference_eps)")
    P, Q = np.asarray(positions, np.float64).reshape(-1, 3), np.asarray(quats, np.float64).reshape(-1, 4)
    outcomes = np.asarray(outcomes, np.uint8)
    n, eps, omega = len(P), list(spec.eps), spec.omega
    if len(outcomes) != n or (success is not None and len(success) != n) or (scores is not None and len(scores) != n):
        raise SpecError(f"{n} grasps but {len(outcomes)} outcomes / labels / scores")
    feas = np.flatnonzero(outcomes == Outcome.FEASIBLE)
    refs = (reference.positions, reference.quats)

    from graspgrid.scoring.robustness import GridRobustness

    grid_q = reference.spec.orientations()
    gr = GridRobustness(reference.spec.step, grid_q, (reference.orientation, reference.ijk), omega=omega)
    keep = gr.robust_set(spec.robust.eps, spec.robust.gamma)
    robust_refs = (gr.ijk[keep] * reference.spec.step, gr.quats[gr.o[keep]])

    idx = PoseIndex(P[feas], Q[feas], omega=omega, workers=workers)
    cov, d = _cov_at(idx, *refs, eps, exact=True)
    rcov, rd = _cov_at(idx, *robust_refs, eps, exact=True)
    cov_s = None
    if success is not None:
        sidx = PoseIndex(P[success], Q[success], omega=omega, workers=workers)
        cov_s = dict(zip(_keys(eps), _cov_at(sidx, *refs, eps, exact=False)[0]))
    succeeded = int(success.sum()) if success is not None else None
    counts = {name: int((outcomes == o).sum()) for o, name in zip(Outcome, OUTCOME_NAMES)}
    summary = {
        "grasps": n,
        "feasible": len(feas),
        "infeasible": {"collision": counts["collision"], "empty": counts["empty"]},
        "feasible_share": len(feas) / n if n else float("nan"),
        "simulated": success is not None,
        "succeeded": succeeded,
        "precision": succeeded / n if succeeded is not None and n else None,
        "precision_feasible": succeeded / len(feas) if succeeded is not None and len(feas) else None,
        "eps": eps,
        "eps_mm_deg": [float(to_mm_deg(e, omega)) for e in eps],
        "eps_source": spec.eps_source or "given",
        "omega": omega,
        "rho_unit": rho_unit(omega),
        "cov1": dict(zip(_keys(eps), cov)),
        "cov1_successful": cov_s,
        "cov2": cov2_from_distances(d),
        "cov3": cov3_from_distances(d),
        "robust": spec.robust.to_dict(),
        "robust_set_size": int(len(keep)),
        "robust_cov1": dict(zip(_keys(eps), rcov)),
        "robust_cov2": cov2_from_distances(rd),
        "robust_cov3": cov3_from_distances(rd),
        "references": len(reference),
        "reference_labels": reference.labels,
        "cpu_seconds": float(cpu_seconds),
        "has_scores": scores is not None,
        "spec_hash": spec.content_hash(),
    }
    feasible = (P, Q, feas)
    curves = _curve(np.arange(n), feasible, success, refs, eps, spec.checkpoints, omega, workers)
    top_k = None
    if scores is not None:
        s = np.asarray(scores, np.float64)
        if not np.all(np.isfinite(s)):
            raise SpecError("scores: every score must be a finite number")
        order = np.lexsort((np.arange(n), -s))  # score descending, ties in set order
        top_k = _curve(order, feasible, success, refs, eps, spec.checkpoints, omega, workers)
        top_k["k"] = top_k.pop("n")
    missed = [
        {"index": int(i), "distance": float(d[i]), "position": reference.positions[i].tolist(), "quat": reference.quats[i].tolist()}
        for i in (missed_grasps(d, spec.missed_k) if len(d) else [])
    ]
    return GraspSetScore(summary, curves, top_k, missed)


def score_in_process(obj, reference: ReferenceSet, poses: np.ndarray, spec: BenchmarkSpec, *, sim_spec=None, scores=None, gripper=None):
    """Check, simulate (with ``sim_spec``, when given) and score ``poses`` in this process, chunk by chunk as the job does.

    The filter is the scattered-pose filter of ``obj`` and the reference's gripper. Returns a :class:`GraspSetScore`.
    """
    from graspgrid.filtering import make_filter

    if spec.gripper != reference.spec.gripper:
        raise SpecError(f"gripper: the grasp set was converted for {spec.gripper!r}, the reference used {reference.spec.gripper!r}")
    gripper = gripper or reference.spec.gripper_description()
    spec = spec.with_reference_eps(reference.spec)
    filt = make_filter(obj, gripper, poses="scattered")
    sim = None
    if sim_spec is not None:
        from graspgrid.simulation.rollout import GraspSimulator

        sim = GraspSimulator(obj, sim_spec, gripper=gripper)
    try:
        T = np.asarray(poses, np.float64).reshape(-1, 4, 4)
        parts = [
            check_grasp_chunk(T[a : a + spec.chunk_samples], feasibility=filt, simulator=sim) for a in range(0, len(T), spec.chunk_samples)
        ]
    finally:
        if sim is not None:
            sim.close()
    cat = np.concatenate
    success = cat([c.success for c in parts]) if sim is not None else None
    return score_grasp_set(
        reference,
        cat([c.positions for c in parts]),
        cat([c.quats for c in parts]),
        cat([c.outcomes for c in parts]),
        success,
        spec,
        scores=scores,
        cpu_seconds=sum(c.cpu_seconds for c in parts),
    )
