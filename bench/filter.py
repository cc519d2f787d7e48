"""Benchmark: the fast exact filter against the exact (reference) filter, side by side.

For each object (default: YCB mug and power drill) it draws ``--orientations`` orientations of
the 5 mm / L = 3 grid (fixed seed) and classifies *all* lattice positions of each with

* the exact path, ``FeasibilityFilter`` (KD-tree pre-pass + per-pose FCL + containment),
* the fast path, ``FastFeasibilityFilter``,

alternating per orientation so both see the same machine load, and counts disagreements.
Rates are poses per CPU-second of this process (``time.process_time``, BLAS pinned to one
thread), so they are per-core rates that other load on the machine disturbs little;
wall-clock rates are reported beside them.
On every ``--pure-every``-th orientation it also times the exact filter with its pre-pass
disabled (every box goes to FCL): "pure per-pose FCL".

The projection: grid sizes of all 21 YCB objects (``GridPlan.build(bounds, GridSpec()).total``)
divided by the measured fast-path rate (mean over the benchmarked poses) = core-hours.

The last line printed is one JSON object (``skipped`` without the YCB meshes). Usage::

    .venv/bin/python bench/filter.py [--orientations 50] [--objects 025_mug 035_power_drill] [--gripper NAME|FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# One core per filter, as in the workers: BLAS reads these when numpy loads it, so they are set first.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from graspgrid.errors import UnreadableMeshError
from graspgrid.filtering.exact import FeasibilityFilter
from graspgrid.filtering.fast import FastFeasibilityFilter
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.objects.catalog import YCB_VIDEO_OBJECTS, resolve_object, ycb_mesh_path


class _NoPrepassTree:
    """Stands in for the reference's KD-tree: "every box is near the surface", so every box goes to FCL."""

    def query(self, x, distance_upper_bound=None):
        return np.zeros(len(x)), None


def bench_object(name: str, n_orient: int, pure_every: int, seed: int, gripper_name: str = DEFAULT_GRIPPER) -> dict:
    obj = resolve_object(f"ycb:{name}")
    spec = GridSpec(gripper=gripper_name)
    gripper = spec.gripper_description()
    plan = GridPlan.build(obj.bounds, spec)
    t = time.perf_counter()
    exact = FeasibilityFilter(obj, gripper)
    t_exact_build = time.perf_counter() - t
    t = time.perf_counter()
    fast = FastFeasibilityFilter(obj, gripper)
    t_fast_build = time.perf_counter() - t
    pure = FeasibilityFilter(obj, gripper)
    pure._tree = _NoPrepassTree()

    rng = np.random.default_rng(seed)
    orients = np.sort(rng.choice(plan.num_orientations, n_orient, replace=False))
    poses = dis = 0
    te = tf = tp = we = wf = 0.0
    clock = time.process_time
    pure_poses = 0
    counts = np.zeros(3, np.int64)
    for j, o in enumerate(orients):
        _, P, q = plan.poses(np.arange(plan.offsets[o], plan.offsets[o + 1]))
        w0, t0 = time.perf_counter(), clock()
        r = exact.classify(P, q)
        w1, t1 = time.perf_counter(), clock()
        x = fast.classify(P, q)
        w2, t2 = time.perf_counter(), clock()
        te += t1 - t0
        tf += t2 - t1
        we += w1 - w0
        wf += w2 - w1
        poses += len(P)
        dis += int(np.count_nonzero(r != x))
        counts += np.bincount(r, minlength=3)
        if pure_every and j % pure_every == 0:
            t0 = clock()
            rp = pure.classify(P, q)
            tp += clock() - t0
            pure_poses += len(P)
            dis += int(np.count_nonzero(rp != r))  # the pre-pass must not change anything either
    st = fast.stats
    return {
        "object": name,
        "triangles": len(obj.mesh.faces),
        "orientations": int(n_orient),
        "poses": int(poses),
        "exact_poses_per_s": poses / te,
        "fast_poses_per_s": poses / tf,
        "pure_fcl_poses_per_s": pure_poses / tp if tp else None,
        "pure_fcl_poses": int(pure_poses),
        "speedup": te / tf,
        "disagreements": dis,
        "outcomes": dict(zip(("feasible", "empty", "collision"), map(int, counts))),
        "band_fraction": {k: v / poses for k, v in st.band.items()},
        "build_seconds": {"exact": t_exact_build, "fast": t_fast_build},
        "wall_exact_poses_per_s": poses / we,
        "wall_fast_poses_per_s": poses / wf,
        "exact_seconds": te,
        "fast_seconds": tf,
        "grid_total": plan.total,
    }


def grid_totals(gripper_name: str = DEFAULT_GRIPPER) -> dict[str, int]:
    spec = GridSpec(gripper=gripper_name)
    return {n: GridPlan.build(resolve_object(f"ycb:{n}").bounds, spec).total for n in YCB_VIDEO_OBJECTS}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=["025_mug", "035_power_drill"])
    ap.add_argument("--orientations", type=int, default=50)
    ap.add_argument("--pure-every", type=int, default=5, help="time pure per-pose FCL on every k-th orientation (0: never)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gripper", default=DEFAULT_GRIPPER, help=f"built-in gripper name or gripper file (default {DEFAULT_GRIPPER})")
    ap.add_argument("--no-projection", action="store_true", help="skip the 21-object core-hour projection (loads all 21 meshes)")
    a = ap.parse_args(argv)
    try:
        for name in [*a.objects, *([] if a.no_projection else YCB_VIDEO_OBJECTS)]:
            ycb_mesh_path(name)
    except UnreadableMeshError as e:
        print(json.dumps({"bench": "filter", "skipped": str(e)}))
        return 0

    per = []
    for name in a.objects:
        r = bench_object(name, a.orientations, a.pure_every, a.seed, a.gripper)
        print(json.dumps(r), flush=True)
        per.append(r)
    poses = sum(r["poses"] for r in per)
    te = sum(r["exact_seconds"] for r in per)
    tf = sum(r["fast_seconds"] for r in per)
    pure_poses = sum(r["pure_fcl_poses"] for r in per)
    tp = sum(r["pure_fcl_poses"] / r["pure_fcl_poses_per_s"] for r in per if r["pure_fcl_poses_per_s"])
    fast_rate = poses / tf
    out = {
        "bench": "filter",
        "poses": poses,
        "exact_poses_per_s": round(poses / te, 1),
        "fast_poses_per_s": round(fast_rate, 1),
        "speedup": round(te / tf, 2),
        "disagreements": sum(r["disagreements"] for r in per),
        "pure_fcl_poses_per_s": round(pure_poses / tp, 1) if tp else None,
        "speedup_vs_pure_fcl": round((tp / pure_poses) / (tf / poses), 2) if tp else None,
        "objects": a.objects,
        "gripper": a.gripper,
        "orientations_per_object": a.orientations,
        "grid": "5 mm / L=3 (all lattice positions of each sampled orientation)",
    }
    if not a.no_projection:
        totals = grid_totals(a.gripper)
        total = sum(totals.values())
        out["ycb21_grid_poses"] = total
        out["ycb21_core_hours_fast"] = round(total / fast_rate / 3600, 1)
        out["ycb21_core_hours_exact"] = round(total / (poses / te) / 3600, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
