"""Benchmark of the grasp simulation on YCB objects.

For each object: draw random grasp ids of its default grid (5 mm, SO(3) level 3), keep
the first ``--n`` feasible ones (the collision filter), simulate them with the default
:class:`~graspgrid.simulation.SimulationSpec` at 1 and 2 rollout threads with early
stopping (the default), once more at 1 thread without it (full-length episodes, side by
side in the same run: ``early_stop_speedup``, ``identical_full_vs_early_stop``), and again
at half the timestep. Reports grasps/s/core (simulated grasps / wall second / threads; on
a shared machine also grasps per CPU second of this process, which other users' load does
not dilute), the success rate, the share of grasps whose episode stopped early
(``early_stop_rate``; ``steps_simulated_fraction`` of the full-length steps were run), and
the label agreement (equal ``object_in_gripper``) with the half-timestep run. The
decomposition is cached (first run per mesh: tens of seconds to minutes).

The last line of the output is one JSON object::

    {"objects": {"025_mug": {"grasps": 500, "success_rate": ..., "grasps_per_s_per_core": {"1": ..., "2": ...},
                 "full_length": {"grasps_per_s_per_core": ..., "grasps_per_cpu_second": ...},
                 "early_stop_speedup": {"wall": ..., "cpu": ...}, "early_stop_rate": ...,
                 "agreement_half_timestep": ..., ...}, ...}, "spec_hash": ..., ...}

Usage: ``python bench/sim.py [--n 500] [--objects 025_mug 004_sugar_box ...] [--gripper NAME|FILE] [--threads 1]
[--no-half-timestep]`` (``--gripper``: the grid, filter and simulation gripper, default franka_panda).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.objects.catalog import resolve_object
from graspgrid.simulation import GraspSimulator, SimulationSpec, build_model

DEFAULT_OBJECTS = ("025_mug", "004_sugar_box", "037_scissors", "011_banana")


def identical(a, b) -> bool:
    """Every label and record of two SimulationResults bitwise equal (NaN positions included)."""
    for name in (
        "status",
        "object_in_gripper",
        "closing_linear",
        "closing_angular",
        "shaking_linear",
        "shaking_angular",
        "final_opening",
        "in_gripper_after_closing",
        "episode_steps",
    ):
        x, y = getattr(a, name), getattr(b, name)
        if not (np.array_equal(x.view(np.uint64), y.view(np.uint64)) if x.dtype.kind == "f" else np.array_equal(x, y)):
            return False
    return a.reasons == b.reasons


def timed_simulate(obj, spec, gm, T, nthread: int, batch_size: int, early_stop: bool = True):
    """(result, wall seconds, CPU seconds of this process) of one simulate call."""
    with GraspSimulator(obj, spec, nthread=nthread, batch_size=batch_size, model=gm, early_stop=early_stop) as sim:
        t0, c0 = time.perf_counter(), time.process_time()
        res = sim.simulate(T)
        return res, time.perf_counter() - t0, time.process_time() - c0


def feasible_grid_grasps(obj, grid: GridSpec, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(ids, (n,4,4) poses) of the first n feasible grasps among random grid ids."""
    plan = GridPlan.build(obj.bounds, grid)
    filt = FeasibilityFilter(obj, grid.gripper_description())
    rng = np.random.default_rng(seed)
    ids_out, T_out, got = [], [], 0
    while got < n:
        ids = rng.permutation(np.unique(rng.integers(0, plan.total, size=50_000)))  # random order: ids are orientation-major
        _, pos, quat = plan.poses(ids)
        keep = filt.classify(pos, quat) == Outcome.FEASIBLE
        ids_out.append(ids[keep])
        T_out.append(poses_to_matrices(pos[keep], quat[keep]))
        got += int(keep.sum())
    return np.concatenate(ids_out)[:n], np.concatenate(T_out)[:n]


def run_object(name: str, args) -> dict:
    obj = resolve_object(f"ycb:{name}")
    spec = SimulationSpec(gripper=args.gripper)
    t0 = time.perf_counter()
    _ids, T = feasible_grid_grasps(obj, GridSpec(step=args.step, so3_level=args.level, gripper=args.gripper), args.n, args.seed)
    t_filter = time.perf_counter() - t0
    t0 = time.perf_counter()
    gm = build_model(obj, spec)
    t_model = time.perf_counter() - t0
    out = {
        "grasps": len(T),
        "hulls": len(gm.decomposition),
        "decomposition_seconds": round(gm.decomposition.seconds, 2),
        "decomposition_cached": gm.decomposition.cached,
        "model_seconds": round(t_model, 3),
        "filter_seconds": round(t_filter, 2),
        "grasps_per_s_per_core": {},
    }
    # full-length episodes and early-stopped ones side by side, one thread, same grasps, same model
    full, wall_full, cpu_full = timed_simulate(obj, spec, gm, T, 1, args.batch_size, early_stop=False)
    ref = None
    for nt in args.threads:
        res, wall, cpu = timed_simulate(obj, spec, gm, T, nt, args.batch_size)
        out["grasps_per_s_per_core"][str(nt)] = round(len(T) / wall / nt, 2)
        out.setdefault("grasps_per_cpu_second", {})[str(nt)] = round(len(T) / cpu, 2)
        if nt == 1:
            out["full_length"] = {
                "grasps_per_s_per_core": round(len(T) / wall_full, 2),
                "grasps_per_cpu_second": round(len(T) / cpu_full, 2),
            }
            out["early_stop_speedup"] = {"wall": round(wall_full / wall, 3), "cpu": round(cpu_full / cpu, 3)}
        if ref is None:
            ref = res
            out["identical_full_vs_early_stop"] = identical(full, res)
        else:
            out.setdefault("identical_across_threads", True)
            out["identical_across_threads"] &= identical(ref, res)
    out.update(
        {
            "success_rate": round(ref.succeeded / len(T), 4),
            "held_after_closing_rate": round(float(np.mean(ref.in_gripper_after_closing)), 4),
            "early_stop_rate": round(float(np.mean(ref.episode_steps < spec.total_steps)), 4),
            "steps_simulated_fraction": round(float(ref.episode_steps.sum()) / (spec.total_steps * len(T)), 4),
            "unstable": ref.unstable,
        }
    )
    if not args.half_timestep:
        print(f"{name}: {json.dumps(out, sort_keys=True)}", flush=True)
        return out
    half = spec.with_timestep(spec.timestep / 2)
    with GraspSimulator(obj, half, nthread=max(args.threads), batch_size=args.batch_size) as sim:
        t0 = time.perf_counter()
        res_h = sim.simulate(T)
        wall_h = time.perf_counter() - t0
    ok = (ref.status == "ok") & (res_h.status == "ok")
    out.update(
        {
            "success_rate": round(ref.succeeded / len(T), 4),
            "held_after_closing_rate": round(float(np.mean(ref.in_gripper_after_closing)), 4),
            "early_stop_rate": round(float(np.mean(ref.episode_steps < spec.total_steps)), 4),
            "steps_simulated_fraction": round(float(ref.episode_steps.sum()) / (spec.total_steps * len(T)), 4),
            "unstable": ref.unstable,
            "success_rate_half_timestep": round(res_h.succeeded / len(T), 4),
            "agreement_half_timestep": round(float(np.mean(ref.object_in_gripper == res_h.object_in_gripper)), 4),
            "half_timestep_grasps_per_s_per_core": round(len(T) / wall_h / max(args.threads), 2),
            "both_ok": int(ok.sum()),
        }
    )
    print(f"{name}: {json.dumps(out, sort_keys=True)}", flush=True)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=list(DEFAULT_OBJECTS))
    p.add_argument("--n", type=int, default=500, help="feasible grid grasps per object")
    p.add_argument("--step", type=float, default=0.005)
    p.add_argument("--level", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--gripper", default=DEFAULT_GRIPPER, help=f"gripper name or file (grid, filter, simulation; default {DEFAULT_GRIPPER})")
    p.add_argument("--no-half-timestep", dest="half_timestep", action="store_false", help="skip the half-timestep run")
    args = p.parse_args()
    t0 = time.perf_counter()
    results = {name: run_object(name, args) for name in args.objects}
    spec = SimulationSpec(gripper=args.gripper)
    print(
        json.dumps(
            {
                "bench": "sim",
                "gripper": args.gripper,
                "objects": results,
                "spec_hash": spec.content_hash(),
                "timestep": spec.timestep,
                "steps_per_grasp": spec.total_steps,
                "simulated_seconds_per_grasp": spec.duration,
                "cpu_count": os.cpu_count(),
                "load_average_1min": round(os.getloadavg()[0], 2),
                "wall_seconds": round(time.perf_counter() - t0, 1),
            },
            sort_keys=True,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
