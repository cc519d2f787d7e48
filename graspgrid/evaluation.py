"""In-process evaluation of one sampler against one dense reference (issue 6 parts 3–4, no service).

:func:`evaluate_sampler` runs sampler S up to a budget of N *feasible* samples, drawn in
chunks, optionally simulates them (when :mod:`graspgrid.simulation` imports and
``simulate`` is requested), and returns coverage curves

* against the number of samples, at log-spaced checkpoints, and
* against the CPU-seconds spent (process CPU time of sampling + filtering [+ simulation],
  cumulated chunk by chunk; the paper names per-unit-of-computation as the fairer
  comparison),

with precision (simulated) or grid precision (the share of samples whose grid cell is a
successful grid grasp), robust coverage (cov1 against robust_{ε,γ}(R), see
:mod:`graspgrid.robustness`), and the reference grasps farthest from the final sample
set ("missed grasps"). :func:`plot_curves` draws them like the paper's Fig. 4
(matplotlib Agg). The service can wrap these: everything here is a pure function of
(object, reference, sampler, parameters, seed, budget).

Curves at a checkpoint n use the first n feasible samples in draw order, and are exact
(:class:`graspgrid.metrics.PoseIndex` on that prefix). ρ and ε in rad (1 mm ≙ 1°).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .metrics import GridCells, PoseIndex, cell_keys, cov1, grid_precision
from .reference import ReferenceSet
from .so3 import so3_grid


def log_checkpoints(n: int, count: int = 12, first: int = 10) -> list[int]:
    """Up to ``count`` log-spaced sample counts from min(first, n) to n (inclusive, distinct)."""
    if n < 1:
        return []
    lo = min(first, n)
    pts = np.unique(np.round(np.logspace(np.log10(lo), np.log10(n), count)).astype(int))
    return [int(v) for v in pts]


@dataclass
class Evaluation:
    """Result of :func:`evaluate_sampler`; :meth:`to_dict` is JSON-able (curves, no poses)."""

    sampler: str
    params: dict
    seed: int
    eps: list[float]  # cov1 radii [rad]
    checkpoints: list[int]
    cpu_seconds: list[float]  # cumulative CPU-seconds at each checkpoint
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

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("sampler", "params", "seed", "eps", "checkpoints", "cpu_seconds",
                                           "coverage", "robust_coverage", "precision", "grid_precision",
                                           "missed", "attempts", "robust_set_size", "references")}
        d["rho_unit"] = "rad (1 mm == 1 deg of arccos|<q,q'>|)"
        return _no_nan(d)


def _no_nan(x):
    if isinstance(x, dict):
        return {k: _no_nan(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_no_nan(v) for v in x]
    if isinstance(x, float) and x != x:
        return None
    return x


def evaluate_sampler(obj, reference: ReferenceSet, sampler: str, params: dict | None = None, *, n: int, seed: int = 0,
                     eps=(0.0872665, 0.174533), chunk: int = 1000, simulate: bool = False, sim_spec=None,
                     robust_eps: float | None = None, gamma: float = 0.5, checkpoints: list[int] | None = None,
                     missed_k: int = 20, feasibility=None, workers: int = -1) -> Evaluation:
    """Evaluate ``sampler`` (name and paper-named params) on ``obj`` against ``reference``.

    n : budget of feasible samples; chunk : feasible samples per chunk (CPU time is
    recorded per chunk and interpolated linearly inside it). simulate : label the samples
    in MuJoCo (needs graspgrid.simulation; raises ImportError otherwise).
    """
    from .cli.cmd_sample import make_filter
    from .gripper import get_gripper
    from .samplers import draw_feasible, make_sampler

    gripper = get_gripper(reference.spec.gripper)
    eps = [float(e) for e in np.atleast_1d(eps)]
    s = make_sampler(sampler, obj, gripper, seed=seed, params=params)
    filt = feasibility if feasibility is not None else make_filter(obj, gripper)
    sim = None
    if simulate:
        from .simulation.rollout import GraspSimulator

        sim = GraspSimulator(obj, sim_spec)
    pos, qua, succ, cum_n, cum_cpu, attempts = [], [], [], [0], [0.0], 0
    try:
        while cum_n[-1] < n:
            m = min(chunk, n - cum_n[-1])
            r = draw_feasible(s, filt, m)
            cpu = r.cpu_seconds
            attempts += r.attempts
            pos.append(r.positions)
            qua.append(r.quats)
            if sim is not None:
                c0 = time.process_time()
                succ.append(np.asarray(sim.simulate(r.matrices()).object_in_gripper, bool))
                cpu += time.process_time() - c0
            cum_n.append(cum_n[-1] + m)
            cum_cpu.append(cum_cpu[-1] + cpu)
    finally:
        if sim is not None:
            sim.close()
    P, Q = np.concatenate(pos), np.concatenate(qua)
    S = np.concatenate(succ) if succ else None
    cps = checkpoints or log_checkpoints(n)
    cpu_at = [float(np.interp(c, cum_n, cum_cpu)) for c in cps]

    cells = GridCells(reference.spec.step, so3_grid(reference.spec.so3_level))
    ref_keys = cell_keys(reference.orientation, reference.ijk)
    samp_keys = cell_keys(*cells.assign(P, Q))
    robust_pos = robust_q = None
    robust_size = None
    if robust_eps is not None:
        from .robustness import GridRobustness

        gr = GridRobustness(reference.spec.step, so3_grid(reference.spec.so3_level),
                            (reference.orientation, reference.ijk))
        keep = gr.robust_set(robust_eps, gamma)
        robust_pos, robust_q = gr.ijk[keep] * reference.spec.step, gr.quats[gr.o[keep]]
        robust_size = int(len(keep))

    cov = {f"{e:.6g}": [] for e in eps}
    rcov = {f"{e:.6g}": [] for e in eps} if robust_eps is not None else None
    prec, gprec = ([] if S is not None else None), []
    d_final = None
    for c in cps:
        idx = PoseIndex(P[:c], Q[:c], workers=workers)
        last = c == cps[-1]  # exact and uncapped at the end (missed grasps), decisions only before
        d, _ = idx.nearest(reference.positions, reference.quats, max_distance=None if last else max(eps),
                           thresholds=None if last else eps)
        for e, v in zip(eps, np.atleast_1d(cov1(d, eps))):
            cov[f"{e:.6g}"].append(float(v))
        if rcov is not None:
            rd, _ = idx.nearest(robust_pos, robust_q, max_distance=max(eps), thresholds=eps)
            for e, v in zip(eps, np.atleast_1d(cov1(rd, eps))):
                rcov[f"{e:.6g}"].append(float(v))
        if prec is not None:
            prec.append(float(S[:c].mean()))
        gprec.append(grid_precision(ref_keys, samp_keys[:c]))
        d_final = d
    from .metrics import missed_grasps

    missed = []
    if d_final is not None and len(d_final):
        for i in missed_grasps(d_final, missed_k):
            missed.append({"index": int(i), "distance": float(d_final[i]),
                           "position": reference.positions[i].tolist(), "quat": reference.quats[i].tolist()})
    return Evaluation(sampler=sampler, params=s.params, seed=seed, eps=eps, checkpoints=cps, cpu_seconds=cpu_at,
                      coverage=cov, robust_coverage=rcov, precision=prec, grid_precision=gprec, missed=missed,
                      positions=P, quats=Q, success=S, attempts=attempts, robust_set_size=robust_size,
                      references=len(reference))


def plot_curves(evaluations: list[Evaluation], path, *, title: str = "", eps_key: str | None = None) -> None:
    """PNG of coverage vs number of samples and vs CPU-seconds (log x), one line per sampler (Fig. 4 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ev in evaluations:
        key = eps_key or next(iter(ev.coverage))
        label = ev.sampler + ("(" + ",".join(f"{v:.3g}" for k, v in ev.params.items() if k != "qmc") + ")"
                              if any(k != "qmc" for k in ev.params) else "")
        if ev.params.get("qmc", "none") != "none":
            label += f" [{ev.params['qmc']}]"
        axes[0].plot(ev.checkpoints, ev.coverage[key], marker="o", ms=3, label=label)
        axes[1].plot(np.maximum(ev.cpu_seconds, 1e-6), ev.coverage[key], marker="o", ms=3, label=label)
    for ax, xl in zip(axes, ("number of feasible samples", "CPU-seconds (sampling + filtering)")):
        ax.set_xscale("log")
        ax.set_xlabel(xl)
        ax.grid(True, which="both", alpha=0.3)
    key = eps_key or (next(iter(evaluations[0].coverage)) if evaluations else "")
    axes[0].set_ylabel(f"coverage cov1 (ε = {key} rad)")
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
