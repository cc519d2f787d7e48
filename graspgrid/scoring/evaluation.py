"""Evaluating one sampler against one dense reference (Eppner et al. 2019, Sec. 4).

Two pure steps, so the same code runs in one process and as a distributed job
(``workers/eval_task.py`` runs step 1 per chunk on Ray and step 2 once at the end):

1. :func:`draw_sample_chunk` draws chunk k of a sampler's feasible samples: the first
   ``n`` candidates of stream (seed, k) that pass the feasibility filters, optionally
   simulated in MuJoCo, with the process CPU-seconds it took (sampling + filtering
   [+ simulation]). Chunk k's random stream is ``SeedSequence([seed, k])``, so a
   chunk's samples depend only on (object, sampler, params, seed, k, size) — never on
   which worker ran it or how often (at-least-once delivery makes the same file).
2. :func:`coverage_curves` scores the concatenated samples (chunk order, then draw
   order) against the reference's successful grasps R: cov1 per ε at log-spaced
   checkpoints of the number of samples, and the cumulative CPU-seconds at each
   checkpoint (chunk totals, interpolated linearly inside a chunk; the paper names
   per-unit-of-computation as the fairer comparison and did not plot it), simulated
   precision, grid precision (share of samples whose grid cell is a successful grid
   grasp), robust coverage (cov1 against robust_{ε,γ}(R), :mod:`graspgrid.scoring.robustness`),
   and, from the final sample set: the paper's ε-free cov2 (exp of minus the largest
   nearest-sample distance of R) and cov3 (exp of minus the mean one), against R and
   against robust_{ε,γ}(R), and the reference grasps farthest from it ("missed grasps").

What to compute is one :class:`~graspgrid.scoring.evaluation_spec.EvaluationSpec` (sampler, params,
budget, seed, ε, robust set, gripper, ...), the same for both steps and both paths.
:func:`evaluate_sampler` runs both in-process; :func:`plot_curves` draws Fig. 4-style
PNGs (matplotlib Agg). ρ and ε in rad under the spec's weight ω [rad/m] (:mod:`graspgrid.scoring.metrics`);
positions [m], quaternions (w, x, y, z) of the ACRONYM hand frame in the object frame.
Curves at checkpoint n use the first n samples and are exact (:class:`PoseIndex`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver
from graspgrid.scoring.metrics import (
    OMEGA,
    GridCells,
    PoseIndex,
    cell_keys,
    cov1,
    cov2_from_distances,
    cov3_from_distances,
    grid_precision,
    missed_grasps,
    rho_unit,
    to_mm_deg,
)
from graspgrid.scoring.reference import ReferenceSet

if TYPE_CHECKING:
    from graspgrid.scoring.evaluation_spec import EvaluationSpec

# The default radii live with the spec that resolves them (no import circle); re-exported here for callers.
from graspgrid.scoring.evaluation_spec import DEFAULT_EPS_MULTIPLES as DEFAULT_EPS_MULTIPLES
from graspgrid.scoring.evaluation_spec import default_eps as default_eps
from graspgrid.scoring.evaluation_spec import reference_resolution as reference_resolution


def log_checkpoints(n: int, count: int = 12, first: int = 10) -> list[int]:
    """Up to ``count`` log-spaced sample counts from min(first, n) to n (inclusive, distinct)."""
    if n < 1:
        return []
    lo = min(first, n)
    pts = np.unique(np.round(np.logspace(np.log10(lo), np.log10(n), count)).astype(int))
    return [int(v) for v in pts]


@dataclass
class SampleChunk:
    """One chunk of feasible samples: positions (n,3) [m], quats (n,4) w,x,y,z, labels if simulated."""

    positions: np.ndarray
    quats: np.ndarray
    attempts: int  # candidates drawn
    cpu_seconds: float  # process CPU seconds: sampling + filtering (+ simulation)
    sampling_cpu_seconds: float  # of which sampling + filtering
    success: np.ndarray | None = None  # (n,) bool object_in_gripper, when simulated
    sim_columns: dict | None = None  # the chunk schema's simulation columns, when simulated


def draw_sample_chunk(
    obj, spec: EvaluationSpec, chunk: int, *, feasibility, simulator=None, max_attempts: int | None = None, gripper=None
) -> SampleChunk:
    """Sample chunk ``chunk`` of ``spec``: its feasible samples from stream SeedSequence([spec.seed, chunk]).

    ``spec.params`` should be canonical (:meth:`EvaluationSpec.with_canonical_params`); the
    sampler and the gripper are the spec's. ``feasibility`` is the filter of ``obj`` and the
    spec's gripper; ``simulator`` labels the samples when given; ``gripper`` is the spec's gripper's
    description (default: resolved among the built-ins). See the module docstring.
    """
    from graspgrid.samplers import draw_feasible, make_sampler

    c0 = time.process_time()
    s = make_sampler(
        spec.sampler,
        obj,
        gripper or spec.gripper_description(),
        seed=np.random.SeedSequence([spec.seed, int(chunk)]),
        params=spec.params,
    )
    r = draw_feasible(s, feasibility, spec.samples_in_chunk(int(chunk)), max_attempts=max_attempts)
    c1 = time.process_time()
    success = cols = None
    if simulator is not None:
        res = simulator.simulate(r.matrices())
        success, cols = np.asarray(res.object_in_gripper, bool), res.columns()
    return SampleChunk(r.positions, r.quats, r.attempts, time.process_time() - c0, c1 - c0, success, cols)


@dataclass
class Evaluation:
    """Result of :func:`coverage_curves`; :meth:`to_dict` is JSON-able (curves, no poses)."""

    sampler: str
    params: dict
    seed: int
    eps: list[float]  # cov1 radii [rad]
    checkpoints: list[int]
    cpu_seconds: list[float]  # cumulative CPU-seconds at each checkpoint (sampling + filtering + simulation)
    coverage: dict[str, list[float]]  # f"{eps:.6g}" -> cov1 at each checkpoint
    robust_coverage: dict[str, list[float]] | None
    precision: list[float] | None  # simulated precision at each checkpoint
    grid_precision: list[float]
    missed: list[dict]  # farthest reference grasps: index, distance [rad], position, quat
    positions: np.ndarray = field(repr=False)
    quats: np.ndarray = field(repr=False)
    success: np.ndarray | None = field(repr=False, default=None)
    attempts: int = 0
    robust_set_size: int | None = None
    references: int = 0
    robust: dict | None = None  # {"eps": rad, "gamma": share} of the robust set, if computed
    reference_labels: str = "simulated"
    sampling_cpu_seconds: list[float] | None = None  # cumulative, sampling + filtering only
    spec_hash: str | None = None  # EvaluationSpec.content_hash() of the spec the curves were computed for
    omega: float = OMEGA  # ρ's weight [rad/m]
    cov2: float | None = None  # the paper's cov2 / cov3 of the final sample set against R (NaN: empty R)
    cov3: float | None = None
    robust_cov2: float | None = None  # ... and against robust_{ε,γ}(R), if computed
    robust_cov3: float | None = None
    eps_source: str = "given"  # how the radii were chosen: "given", or derived from the reference's resolution
    param_labels: dict = field(default_factory=dict)  # the parameters as the user wrote them ('pi/6'), for display

    def to_dict(self) -> dict:
        d = {
            k: getattr(self, k)
            for k in (
                "sampler",
                "params",
                "seed",
                "eps",
                "checkpoints",
                "cpu_seconds",
                "coverage",
                "robust_coverage",
                "precision",
                "grid_precision",
                "missed",
                "attempts",
                "robust_set_size",
                "references",
                "robust",
                "reference_labels",
                "sampling_cpu_seconds",
                "spec_hash",
                "omega",
                "cov2",
                "cov3",
                "robust_cov2",
                "robust_cov3",
                "eps_source",
                "param_labels",
            )
        }
        d["eps_mm_deg"] = [float(to_mm_deg(e, self.omega)) for e in self.eps]
        d["rho_unit"] = rho_unit(self.omega)
        d["samples"] = int(len(self.positions))
        return json_safe(d)


def json_safe(x):
    """NaN (e.g. the coverage of an empty set) -> None in nested dicts/lists, so the output is strict JSON."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and x != x:
        return None
    return x


def coverage_curves(reference: ReferenceSet, chunks: Sequence[SampleChunk], spec: EvaluationSpec, *, workers: int = -1) -> Evaluation:
    """Curves of the sample ``chunks`` (in chunk order) against ``reference``, as ``spec`` asks; see the module docstring.

    Each chunk brings its poses, candidate count and CPU-seconds; precision needs every
    chunk's simulation labels (else it is None). ``spec.params`` are reported as given
    (canonical in both callers). workers : threads of the nearest-neighbour queries (-1: all).
    """
    chunks = list(chunks)
    P = np.concatenate([c.positions for c in chunks]).reshape(-1, 3) if chunks else np.zeros((0, 3))
    Q = np.concatenate([c.quats for c in chunks]).reshape(-1, 4) if chunks else np.zeros((0, 4))
    P, Q = np.asarray(P, np.float64), np.asarray(Q, np.float64)
    labelled = bool(chunks) and all(c.success is not None for c in chunks)
    S = np.concatenate([np.asarray(c.success, bool) for c in chunks]) if labelled else None
    n = len(P)
    cum_n = np.concatenate([[0], np.cumsum([len(c.positions) for c in chunks])]).astype(np.float64)
    cum_cpu = np.concatenate([[0.0], np.cumsum([c.cpu_seconds for c in chunks])])
    cum_s = np.concatenate([[0.0], np.cumsum([c.sampling_cpu_seconds for c in chunks])])
    assert spec.eps is not None  # both callers resolve the radii (with_reference_eps; a job spec requires them)
    eps = list(spec.eps)
    cps = [c for c in log_checkpoints(n, spec.checkpoints) if 1 <= c <= n]
    cpu_at = [float(np.interp(c, cum_n, cum_cpu)) for c in cps]
    samp_at = [float(np.interp(c, cum_n, cum_s)) for c in cps]
    robust = spec.robust

    grid_q = reference.spec.orientations()
    cells = GridCells(reference.spec.step, grid_q)
    ref_keys = cell_keys(reference.orientation, reference.ijk, len(grid_q))
    samp_keys = cells.keys(P, Q) if n else np.zeros(0, np.int64)
    robust_pos = robust_q = robust_size = None
    if robust is not None:
        from graspgrid.scoring.robustness import GridRobustness

        gr = GridRobustness(reference.spec.step, grid_q, (reference.orientation, reference.ijk), omega=spec.omega)
        keep = gr.robust_set(robust.eps, robust.gamma)
        robust_pos, robust_q = gr.ijk[keep] * reference.spec.step, gr.quats[gr.o[keep]]
        robust_size = int(len(keep))

    cov: dict[str, list[float]] = {f"{e:.6g}": [] for e in eps}
    rcov: dict[str, list[float]] | None = {f"{e:.6g}": [] for e in eps} if robust is not None else None
    prec: list[float] | None = [] if S is not None else None
    gprec, d_final, rd_final = [], None, None
    for c in cps:
        idx = PoseIndex(P[:c], Q[:c], omega=spec.omega, workers=workers)
        last = c == cps[-1]  # exact and uncapped at the end (missed grasps); decisions only before
        d, _ = idx.nearest(reference.positions, reference.quats, max_distance=None if last else max(eps), thresholds=None if last else eps)
        for e, v in zip(eps, np.atleast_1d(cov1(d, eps))):
            cov[f"{e:.6g}"].append(float(v))
        if rcov is not None:
            rd, _ = idx.nearest(robust_pos, robust_q, max_distance=None if last else max(eps), thresholds=None if last else eps)
            for e, v in zip(eps, np.atleast_1d(cov1(rd, eps))):
                rcov[f"{e:.6g}"].append(float(v))
            rd_final = rd
        if prec is not None:
            assert S is not None  # prec is a list only when S is
            prec.append(float(S[:c].mean()))
        gprec.append(grid_precision(ref_keys, samp_keys[:c]))
        d_final = d
    missed = []
    if d_final is not None and len(d_final):
        for i in missed_grasps(d_final, spec.missed_k):
            missed.append(
                {
                    "index": int(i),
                    "distance": float(d_final[i]),
                    "position": reference.positions[i].tolist(),
                    "quat": reference.quats[i].tolist(),
                }
            )
    return Evaluation(
        sampler=spec.sampler,
        params=dict(spec.params),
        seed=spec.seed,
        eps=eps,
        checkpoints=cps,
        cpu_seconds=cpu_at,
        coverage=cov,
        robust_coverage=rcov,
        precision=prec,
        grid_precision=gprec,
        missed=missed,
        positions=P,
        quats=Q,
        success=S,
        attempts=int(sum(c.attempts for c in chunks)),
        robust_set_size=robust_size,
        references=len(reference),
        robust=None if robust is None else robust.to_dict(),
        reference_labels=reference.labels,
        sampling_cpu_seconds=samp_at,
        spec_hash=spec.content_hash(),
        omega=spec.omega,
        eps_source=spec.eps_source or "given",
        param_labels=dict(spec.param_labels),
        **_final_cov23(d_final, rd_final, len(reference), robust_size),
    )


def _final_cov23(d, rd, references: int, robust_size: int | None) -> dict:
    """cov2 / cov3 of the final sample set from its exact, uncapped distances (no samples: 0; empty R: NaN)."""
    inf = np.full(references, np.inf)
    out = {"cov2": cov2_from_distances(inf if d is None else d), "cov3": cov3_from_distances(inf if d is None else d)}
    if robust_size is not None:
        rinf = np.full(robust_size, np.inf)
        out["robust_cov2"] = cov2_from_distances(rinf if rd is None else rd)
        out["robust_cov3"] = cov3_from_distances(rinf if rd is None else rd)
    return out


def evaluate_sampler(
    obj,
    reference: ReferenceSet,
    spec: EvaluationSpec,
    *,
    sim_spec=None,
    feasibility=None,
    workers: int = -1,
    grippers: GripperResolver = BUILTIN_GRIPPERS,
) -> Evaluation:
    """Evaluate the sampler of ``spec`` on ``obj`` against ``reference``, in this process.

    Chunk k of ``spec.n`` feasible samples is drawn from stream (seed, k), as the
    distributed job draws it: same spec, same samples, same curves. ``spec.simulate``
    None simulates when the reference's labels are simulated; the samples are labelled
    with ``sim_spec`` (default :class:`~graspgrid.simulation.spec.SimulationSpec`).
    The gripper is the spec's (found by ``grippers``); it must be the one the reference was computed with.
    """
    from graspgrid.filtering import make_filter

    if spec.gripper != reference.spec.gripper:
        raise SpecError(f"gripper: the evaluation names {spec.gripper!r}, but the reference was computed with {reference.spec.gripper!r}")
    simulate = spec.simulate if spec.simulate is not None else reference.labels == "simulated"
    gripper = spec.gripper_description(grippers)
    spec = replace(spec.with_canonical_params(obj, grippers).with_reference_eps(reference.spec), simulate=simulate)
    filt = feasibility if feasibility is not None else make_filter(obj, gripper, poses="scattered")
    sim = None
    if simulate:
        from graspgrid.simulation.rollout import GraspSimulator

        sim = GraspSimulator(obj, sim_spec, gripper=gripper)
    try:
        parts = [draw_sample_chunk(obj, spec, k, feasibility=filt, simulator=sim, gripper=gripper) for k in range(spec.num_sample_chunks)]
    finally:
        if sim is not None:
            sim.close()
    return coverage_curves(reference, parts, spec, workers=workers)


def sampler_label(sampler: str, params: dict, labels: dict | None = None) -> str:
    """'antipodal(π/6,0)' / 'uniform [sobol]': a legend label from a sampler's canonical params.

    ``labels`` are the parameters as the user wrote them ('pi/6'), shown instead of the
    canonical float (``pi`` rendered as π); the others are shown to 3 significant digits.
    """
    labels = labels or {}
    shown = {k: v for k, v in params.items() if k != "qmc"}
    text = [str(labels[k]).replace(" ", "").replace("pi", "π") if k in labels else f"{v:.3g}" for k, v in shown.items()]
    label = sampler + ("(" + ", ".join(text) + ")" if shown else "")
    if params.get("qmc", "none") != "none":
        label += f" [{params['qmc']}]"
    return label


def eps_label(key: str, omega: float) -> str:
    """'ε = 0.436 rad (50 mm-deg)': a radius key of :attr:`Evaluation.coverage` in both units."""
    return f"ε = {float(key):.3g} rad ({float(to_mm_deg(float(key), omega)):.3g} mm-deg)"


def plot_curves(evaluations: list[Evaluation], path, *, title: str = "", eps_key: str | None = None) -> None:
    """PNG of coverage vs number of samples and vs CPU-seconds (log x), one line per sampler and ε (Fig. 4 style).

    Every ε of each evaluation is drawn (one line style per ε), or only ``eps_key``; the
    legend names each ε in rad and mm-deg.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = ("-", "--", ":", "-.")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for i, ev in enumerate(evaluations):
        color = f"C{i % 10}"
        keys = [eps_key] if eps_key else list(ev.coverage)
        for j, key in enumerate(keys):
            label = f"{sampler_label(ev.sampler, ev.params, getattr(ev, 'param_labels', None))}, {eps_label(key, ev.omega)}"
            kw = dict(marker="o", ms=3, color=color, linestyle=styles[j % len(styles)], label=label)
            axes[0].plot(ev.checkpoints, ev.coverage[key], **kw)
            axes[1].plot(np.maximum(ev.cpu_seconds, 1e-6), ev.coverage[key], **kw)
    for ax, xl in zip(axes, ("number of feasible samples", "CPU-seconds (sampling + filtering + simulation)")):
        ax.set_xscale("log")
        ax.set_xlabel(xl)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("coverage cov1")
    if evaluations:
        axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
