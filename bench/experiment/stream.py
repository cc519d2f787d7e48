"""One part of the experiment: one sampler on one object, streamed in batches and checkpointed.

Batch k holds feasible samples [k·B, (k+1)·B) of the part (B = ``batch``), drawn by
:func:`graspgrid.scoring.evaluation.draw_sample_chunk` from random stream SeedSequence([seed, k])
— so batch k depends only on (object, sampler, params, seed, k, B), and a resumed part
draws exactly the batches an uninterrupted one would. No sample is kept after its batch;
the coverage state is, per ω:

* ``covered`` (|E|, |R|) bool: reference grasp g is within ε of some sample so far. Updated
  per segment by exact threshold decisions (:meth:`graspgrid.scoring.metrics.PoseIndex.nearest`
  with ``thresholds``) of the grasps not yet covered at every ε. cov1_ε = mean(covered[ε]).
* ``d`` (|R|,) float64: the exact ρ-nearest-sample distance of every reference grasp.
  Updated per segment by exact nearest-neighbour queries against an index of the
  segment's samples, capped (``max_distance``) at each grasp group's current largest d:
  a grasp whose nearest segment sample is farther than its current d keeps it, and the
  capped query is exact about that. cov2 = exp(−max d), cov3 = exp(−mean d).
* Robust coverage is the same against robust_{ε,γ}(R) ⊂ R: covered / d restricted to its
  rows (cov1 against that set at every ε, and its cov3).

A segment is the samples between two consecutive checkpoints (:func:`.settings.checkpoints`)
inside one batch, so the curves at checkpoint n are exactly those of the first n samples
(cov1 is non-decreasing in n by construction). The first ``sim_n`` samples are simulated
with the default SimulationSpec (the reference's) for precision. After every batch the
state goes to ``<label>.npz`` and ``<label>.json`` (atomic replace; the JSON names the
npz it belongs to), so a killed part resumes after its last finished batch.

CPU seconds are process CPU of this process: ``sampling_cpu_s`` (sampling + filtering,
the x axis of the CPU plots; interpolated linearly inside a batch), ``nn_cpu_s`` (the
coverage updates), ``sim_cpu_s`` (simulation); wall seconds per batch as well.
"""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path

import numpy as np

from .settings import checkpoints, read_json, save_npz_atomic, write_json_atomic

D_GROUPS = 8  # capped nearest-neighbour groups per update (grasps sorted by their current d)


@functools.lru_cache(maxsize=1)  # the object a worker is on, and its filter (tasks come object by object)
def _object(ref: str):
    from graspgrid.filtering import make_filter
    from graspgrid.grippers.builtins import franka_panda
    from graspgrid.objects.catalog import resolve_object

    obj = resolve_object(ref)
    return obj, make_filter(obj, franka_panda(), poses="scattered")


class CoverageState:
    """Per-ω coverage of R by the samples seen so far (see the module docstring).

    Rt (|R|,3) [m], Rq (|R|,4) w,x,y,z; eps {ω name: (|E|,) rad}; omegas {name: rad/m};
    robust {ω name: rows of R in robust_{ε,γ}(R)}.
    """

    def __init__(self, Rt, Rq, omegas: dict, eps: dict, robust: dict, arrays: dict | None = None):
        self.Rt, self.Rq, self.omegas, self.eps, self.robust = Rt, Rq, omegas, eps, robust
        m = len(Rt)
        self.covered = {w: np.zeros((len(eps[w]), m), bool) for w in omegas}
        self.d = {w: np.full(m, np.inf) for w in omegas}
        if arrays is not None:
            for w in omegas:
                self.covered[w] = np.asarray(arrays[f"covered_{w}"], bool)
                self.d[w] = np.asarray(arrays[f"d_{w}"], np.float64)

    def arrays(self) -> dict:
        out = {f"covered_{w}": c for w, c in self.covered.items()}
        out.update({f"d_{w}": d for w, d in self.d.items()})
        return out

    def update(self, t: np.ndarray, q: np.ndarray) -> None:
        """Fold samples (n,3) / (n,4) into the state, exactly."""
        from graspgrid.scoring.metrics import PoseIndex, within

        if len(t) == 0 or len(self.Rt) == 0:
            return
        for w, omega in self.omegas.items():
            idx = PoseIndex(t, q, omega=omega, workers=1)
            eps = self.eps[w]
            cov = self.covered[w]
            rows = np.flatnonzero(~cov.all(axis=0))
            if len(rows):
                dist, _ = idx.nearest(self.Rt[rows], self.Rq[rows], max_distance=float(eps.max()), thresholds=eps)
                cov[:, rows] |= within(dist[None, :], eps[:, None])
            d = self.d[w]
            for rows in np.array_split(np.argsort(d, kind="stable"), D_GROUPS):
                if not len(rows):
                    continue
                cap = float(d[rows].max())
                dist, _ = idx.nearest(self.Rt[rows], self.Rq[rows], max_distance=None if np.isinf(cap) else cap)
                d[rows] = np.minimum(d[rows], dist)

    def row(self) -> dict:
        """The metrics now: cov1 / robust cov1 per ε key, cov2, cov3, robust cov3, per ω (None for an empty set)."""
        out: dict = {"cov1": {}, "robust_cov1": {}, "cov2": {}, "cov3": {}, "robust_cov3": {}}
        for w in self.omegas:
            keys = [f"{e:.6g}" for e in self.eps[w]]
            cov, d, rb = self.covered[w], self.d[w], self.robust[w]
            out["cov1"][w] = {k: float(v) for k, v in zip(keys, cov.mean(axis=1))} if cov.shape[1] else None
            out["robust_cov1"][w] = {k: float(v) for k, v in zip(keys, cov[:, rb].mean(axis=1))} if len(rb) else None
            out["cov2"][w] = float(np.exp(-d.max())) if len(d) else None
            out["cov3"][w] = float(np.exp(-d.mean())) if len(d) else None
            out["robust_cov3"][w] = float(np.exp(-d[rb].mean())) if len(rb) else None
        return out


def run_part(task: dict) -> dict:
    """Run (or resume, or return the cached result of) one part; ``task`` from compare_samplers.

    Keys: ref, name, label, sampler, params, n, batch, sim_n, seed, eps {ω: rad list},
    omegas {ω: rad/m}, prepared (npz path), state_dir, key (settings hash),
    stop_after_batches (test hook: exit the process abruptly after that many batches).
    """
    from graspgrid.geometry.transforms import poses_to_matrices
    from graspgrid.scoring.evaluation import draw_sample_chunk
    from graspgrid.scoring.evaluation_spec import EvaluationSpec

    t_start = time.perf_counter()
    state_dir = Path(task["state_dir"])
    stem = task["file"]
    meta = read_json(state_dir / f"{stem}.json")
    if meta is not None and meta.get("key") == task["key"] and meta.get("done"):
        return meta
    prep = np.load(task["prepared"])
    Rt, Rq = prep["positions"], prep["quats"]
    omegas = task["omegas"]
    eps = {w: np.asarray(task["eps"][w], np.float64) for w in omegas}
    robust = {w: prep[f"robust_{w}"] for w in omegas}
    arrays = None
    if meta is not None and meta.get("key") == task["key"] and (state_dir / meta["npz"]).is_file():
        arrays = np.load(state_dir / meta["npz"])
    else:
        meta = {
            "key": task["key"],
            "label": task["label"],
            "object": task["name"],
            "n": task["n"],
            "batches": [],
            "rows": [],
            "done": False,
        }
    state = CoverageState(Rt, Rq, omegas, eps, robust, arrays)
    obj, filt = _object(task["ref"])
    spec = EvaluationSpec(
        sampler=task["sampler"], params=task["params"], n=task["n"], chunk_samples=task["batch"], seed=task["seed"], simulate=False
    ).with_canonical_params(obj)
    cps = checkpoints(task["n"], extra=task.get("extra_checkpoints", ()))
    sim = None
    ran = 0
    for k in range(len(meta["batches"]), spec.num_sample_chunks):
        t0 = time.perf_counter()
        chunk = draw_sample_chunk(obj, spec, k, feasibility=filt)
        a = k * spec.chunk_samples
        b = a + len(chunk.positions)
        c_sim = time.process_time()
        success = None
        if a < task["sim_n"]:
            from graspgrid.simulation.rollout import GraspSimulator

            sim = sim or GraspSimulator(obj, None)
            m = min(task["sim_n"], b) - a
            success = np.asarray(sim.simulate(poses_to_matrices(chunk.positions[:m], chunk.quats[:m])).object_in_gripper, bool)
            meta["sim_success"] = meta.get("sim_success", []) + success.astype(int).tolist()
        c_nn = time.process_time()
        sim_cpu = c_nn - c_sim
        prev = meta["batches"][-1] if meta["batches"] else {"sampling_cpu_s": 0.0, "attempts": 0}
        stops = sorted({c for c in cps if a < c <= b} | {b})
        start = a
        for c in stops:
            state.update(chunk.positions[start - a : c - a], chunk.quats[start - a : c - a])
            start = c
            if c in cps:
                row = {"n": c, "sampling_cpu_s": prev["sampling_cpu_s"] + chunk.sampling_cpu_seconds * (c - a) / max(1, b - a)}
                row.update(state.row())
                hits = meta.get("sim_success", [])
                if c <= len(hits):
                    row["precision"] = float(np.mean(hits[:c]))
                meta["rows"].append(row)
        nn_cpu = time.process_time() - c_nn
        meta["batches"].append(
            {
                "k": k,
                "n": b,
                "attempts": prev["attempts"] + chunk.attempts,
                "sampling_cpu_s": prev["sampling_cpu_s"] + chunk.sampling_cpu_seconds,
                "batch_sampling_cpu_s": round(chunk.sampling_cpu_seconds, 4),
                "batch_sim_cpu_s": round(sim_cpu, 4),
                "batch_nn_cpu_s": round(nn_cpu, 4),
                "batch_wall_s": round(time.perf_counter() - t0, 4),
            }
        )
        meta["done"] = k + 1 == spec.num_sample_chunks
        meta["npz"] = f"{stem}.b{k:04d}.npz"
        save_npz_atomic(state_dir / meta["npz"], **state.arrays())
        write_json_atomic(state_dir / f"{stem}.json", meta)
        for old in state_dir.glob(f"{stem}.b*.npz"):  # the JSON now names the new state
            if old.name != meta["npz"]:
                old.unlink(missing_ok=True)
        ran += 1  # noqa: SIM113 - counts batches run by this call, not the loop index
        if task.get("stop_after_batches") and ran >= task["stop_after_batches"] and not meta["done"]:
            os._exit(75)  # test hook: stop like a killed run (no cleanup)
    if sim is not None:
        sim.close()
    if meta["done"] and meta.get("finished_wall_s") is None:
        meta["finished_wall_s"] = round(time.perf_counter() - t_start, 2)
        write_json_atomic(state_dir / f"{stem}.json", meta)
    return meta
