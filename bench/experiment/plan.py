"""``--plan``: measure each part's rate on small pieces and predict the run's wall time.

Per object, at its reference resolution (all CPU-seconds are this process's, one thread):

* reference: the grid's pose count (exact, :class:`graspgrid.geometry.grid.GridPlan`); ``PLAN_CHUNKS``
  random grid chunks through the fast grid filter (poses / CPU-s and the feasible share);
  ``PLAN_SIMS`` of their feasible poses simulated with the default SimulationSpec (grasps /
  CPU-s and the held share, hence |R| ≈ poses · feasible share · held share);
* each sampler configuration: ``PLAN_SAMPLES`` feasible samples (feasible samples / CPU-s);
* coverage update: the feasible grid poses of those chunks as a proxy R, two segments of
  ``PLAN_NN_SEGMENT`` samples folded into a :class:`~.stream.CoverageState` (both ω): the cost
  per reference grasp of a cold (first) and a warm segment update, scaled to |R| and to the
  part's number of segments (checkpoints + batch ends);
* robust set: :class:`graspgrid.scoring.robustness.GridRobustness` on the proxy R, scaled to |R|.

Prediction: reference wall = CPU / ``--jobs``; parts are scheduled longest first on ``--jobs``
processes (each part's CPU = n / sampler rate + coverage updates + sim_n / simulation rate).
The same rates give the reference time of every object at 1 cm and 2 cm (the alternatives
table), so a resolution can be chosen against ``--budget-hours``. Writes ``<out>/plan.json``.
"""

from __future__ import annotations

import heapq
import json
import time

import numpy as np

from .settings import checkpoints, configurations, write_json_atomic

PLAN_CHUNKS = 4
PLAN_SIMS = 48
PLAN_SAMPLES = 1500
PLAN_NN_SEGMENT = 10_000
FIGURES_S = 60.0  # figures, claims and results.json at the end


def _cpu(fn):
    c0 = time.process_time()
    out = fn()
    return out, time.process_time() - c0


def measure_object(o: dict, args, omegas: dict, eps: dict) -> dict:
    from graspgrid.filtering import Outcome, make_filter
    from graspgrid.geometry.grid import GridPlan
    from graspgrid.geometry.transforms import poses_to_matrices
    from graspgrid.grippers.builtins import franka_panda
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.samplers import draw_feasible, make_sampler
    from graspgrid.scoring.robustness import GridRobustness
    from graspgrid.simulation.rollout import GraspSimulator

    from .reference import grid_spec
    from .stream import CoverageState

    obj = resolve_object(o["ref"])
    gripper = franka_panda()
    spec = grid_spec(o["step"], o["level"])
    plan = GridPlan.build(obj.bounds, spec)
    alt = {f"{s * 100:g}cm": GridPlan.build(obj.bounds, grid_spec(s, o["level"])).total for s in (0.01, 0.02)}
    filt = make_filter(obj, gripper, "fast")
    rng = np.random.default_rng(0)
    pos, quat, ori, poses, fcpu = [], [], [], 0, 0.0
    for k in rng.choice(plan.num_chunks, size=min(PLAN_CHUNKS, plan.num_chunks), replace=False):
        ch = plan.chunk(int(k))
        out, c = _cpu(lambda ch=ch: filt.classify(ch.positions, ch.quats))
        ok = np.asarray(out) == Outcome.FEASIBLE
        pos.append(ch.positions[ok]), quat.append(ch.quats[ok]), ori.append(ch.orientation[ok].astype(np.int64))
        poses, fcpu = poses + len(ch), fcpu + c
    P, Q, O = np.concatenate(pos), np.concatenate(quat), np.concatenate(ori)
    feasible_share = len(P) / poses
    sim, build_cpu = _cpu(lambda: GraspSimulator(obj, None))
    pick = rng.choice(len(P), size=min(PLAN_SIMS, len(P)), replace=False)
    res, scpu = _cpu(lambda: sim.simulate(poses_to_matrices(P[pick], Q[pick])))
    sim.close()
    held_share = float(np.mean(res.object_in_gripper)) if len(pick) else 0.0
    sim_rate = len(pick) / max(scpu, 1e-9)
    sfilt = make_filter(obj, gripper, poses="scattered")
    rates = {}
    for label, (sampler, params, _) in configurations(args.sobol).items():
        s = make_sampler(sampler, obj, gripper, seed=0, params=params)
        r = draw_feasible(s, sfilt, PLAN_SAMPLES)
        rates[label] = PLAN_SAMPLES / max(r.cpu_seconds, 1e-9)
    s = make_sampler("antipodal", obj, gripper, seed=1, params={"alpha": np.pi / 2, "s_min": 0.0})
    segs = draw_feasible(s, sfilt, 2 * PLAN_NN_SEGMENT)
    state = CoverageState(P, Q, omegas, {w: np.asarray(e) for w, e in eps.items()}, {w: np.zeros(0, np.int64) for w in omegas})
    _, cold = _cpu(lambda: state.update(segs.positions[:PLAN_NN_SEGMENT], segs.quats[:PLAN_NN_SEGMENT]))
    _, warm = _cpu(lambda: state.update(segs.positions[PLAN_NN_SEGMENT:], segs.quats[PLAN_NN_SEGMENT:]))
    ijk = np.rint(P / spec.step).astype(np.int64)
    from graspgrid.scoring.metrics import mm_deg

    def robust():
        for om in omegas.values():
            GridRobustness(spec.step, spec.orientations(), (O, ijk), omega=om).robust_set(mm_deg(args.robust_eps, om), args.gamma)

    _, rcpu = _cpu(robust)
    feasible = plan.total * feasible_share
    R = feasible * held_share
    return {
        "object": o["name"],
        "step": o["step"],
        "level": o["level"],
        "poses": plan.total,
        "poses_alternatives": alt,
        "filter_poses_per_cpu_s": poses / max(fcpu, 1e-9),
        "feasible_share": feasible_share,
        "sim_grasps_per_cpu_s": sim_rate,
        "sim_build_cpu_s": build_cpu,
        "held_share": held_share,
        "feasible_est": feasible,
        "reference_size_est": R,
        "proxy_reference_size": len(P),
        "sampler_feasible_per_cpu_s": rates,
        "nn_cpu_s_per_grasp_cold": cold / max(1, len(P)),
        "nn_cpu_s_per_grasp_warm": warm / max(1, len(P)),
        "robust_cpu_s_per_grasp": rcpu / max(1, len(P)),
    }


def predict(m: dict, args) -> dict:
    """Predicted CPU / wall seconds of one object's reference and parts from its measured rates."""
    ref_cpu = m["poses"] / m["filter_poses_per_cpu_s"] + m["feasible_est"] / m["sim_grasps_per_cpu_s"]
    per_pose = ref_cpu / m["poses"]
    parts = {}
    for label, (_, _, budget) in configurations(args.sobol).items():
        n = args.n_large if budget == "large" else args.n_small
        segments = len(checkpoints(n, extra=(args.n_small, args.n_large))) + -(-n // args.batch)
        nn = m["reference_size_est"] * (m["nn_cpu_s_per_grasp_cold"] + (segments - 1) * m["nn_cpu_s_per_grasp_warm"])
        sim = min(args.sim_n, n) / m["sim_grasps_per_cpu_s"] + m["sim_build_cpu_s"]
        parts[label] = {"sampling_cpu_s": n / m["sampler_feasible_per_cpu_s"][label], "nn_cpu_s": nn, "sim_cpu_s": sim}
        parts[label]["cpu_s"] = sum(parts[label].values())
    return {
        "reference_cpu_s": ref_cpu,
        "reference_wall_s": ref_cpu / max(1, args.jobs),
        "reference_wall_s_alternatives": {k: v * per_pose / max(1, args.jobs) for k, v in m["poses_alternatives"].items()},
        "prepare_cpu_s": m["reference_size_est"] * m["robust_cpu_s_per_grasp"] + 5.0,
        "parts": parts,
    }


def schedule(durations: list[float], jobs: int) -> float:
    """Makespan of longest-first scheduling on ``jobs`` processes."""
    loads = [0.0] * max(1, jobs)
    for d in sorted(durations, reverse=True):
        heapq.heapreplace(loads, loads[0] + d)
    return max(loads)


def run_plan(args, objects: list[dict], omegas: dict, eps: dict) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    measured, predicted = [], []
    for o in objects:
        print(f"[plan] measuring {o['name']} at {o['step'] * 100:g} cm / L = {o['level']} ...", flush=True)
        m = measure_object(o, args, omegas, eps)
        measured.append(m)
        predicted.append(predict(m, args))
    ref_wall = sum(p["reference_wall_s"] for p in predicted)
    prep = sum(p["prepare_cpu_s"] for p in predicted)
    part_cpu = [q["cpu_s"] for p in predicted for q in p["parts"].values()]
    parts_wall = schedule(part_cpu, args.jobs)
    total = ref_wall + prep + parts_wall + FIGURES_S
    print(
        f"\n{'object':16s} {'grid':>9s} {'poses':>12s} {'feasible':>10s} {'|R|':>9s} {'filter/s':>9s} {'sim/s':>7s} {'ref wall':>9s}  (1 cm | 2 cm)"
    )
    for m, p in zip(measured, predicted):
        a = p["reference_wall_s_alternatives"]
        print(
            f"{m['object']:16s} {m['step'] * 100:>4g}cm L{m['level']} {m['poses']:>12,} {m['feasible_est']:>10,.0f} {m['reference_size_est']:>9,.0f} "
            f"{m['filter_poses_per_cpu_s']:>9,.0f} {m['sim_grasps_per_cpu_s']:>7,.0f} {p['reference_wall_s'] / 60:>7.1f} m  "
            f"({a['1cm'] / 60:.1f} m | {a['2cm'] / 60:.1f} m)"
        )
    print(f"\n{'part':26s}" + "".join(f" {m['object'][:14]:>30s}" for m in measured))
    print(f"{'':26s}" + "".join(f" {'feas/CPU-s  samp+nn+sim CPU-s':>30s}" for _ in measured))
    for label in predicted[0]["parts"]:
        row = ""
        for m, p in zip(measured, predicted):
            q = p["parts"][label]
            row += f" {m['sampler_feasible_per_cpu_s'][label]:>9,.0f} {q['sampling_cpu_s']:>6.0f}+{q['nn_cpu_s']:>5.0f}+{q['sim_cpu_s']:>4.0f} s"
        print(f"{label:26s}{row}")
    verdict = "fits" if total <= args.budget_hours * 3600 else "does NOT fit"
    print(
        f"\npredicted wall: references {ref_wall / 60:.1f} min + robust sets {prep / 60:.1f} min + parts {parts_wall / 60:.1f} min "
        f"({sum(part_cpu) / 3600:.2f} CPU-h on {args.jobs} processes) + outputs {FIGURES_S / 60:.0f} min = {total / 3600:.2f} h; "
        f"{verdict} the {args.budget_hours:g} h budget",
        flush=True,
    )
    out = {
        "bench": "compare_samplers --plan",
        "predicted_wall_s": round(total, 1),
        "budget_s": args.budget_hours * 3600,
        "fits": total <= args.budget_hours * 3600,
        "references_wall_s": round(ref_wall, 1),
        "prepare_s": round(prep, 1),
        "parts_wall_s": round(parts_wall, 1),
        "measured": measured,
        "predicted": predicted,
        "plan_wall_s": round(time.perf_counter() - t0, 1),
        "plan_cpu_s": round(time.process_time() - c0, 1),
    }
    write_json_atomic(args.out / "plan.json", out)
    print(
        json.dumps(
            {
                k: out[k]
                for k in ("bench", "predicted_wall_s", "budget_s", "fits", "references_wall_s", "parts_wall_s", "plan_wall_s", "plan_cpu_s")
            }
        )
    )
    return out
