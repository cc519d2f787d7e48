"""Per-outcome rates (collision / empty / feasible) of whole coarse grids of a few YCB objects.

Usage: python bench/outcome_rates.py [--step 0.02] [--level 2] [objects ...]
Prints one line per object, then (last line) one JSON object (``skipped`` without the YCB meshes of
../shared/data/ycb or GRASPGRID_YCB_DIR). The paper reports ≈ 0.32 % of its
grid feasible; its grid used an orientation-free bound about 9.7x larger than graspgrid's
per-orientation bound (see README), so the comparable figure is feasible / orientation-free size.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from graspgrid.errors import UnreadableMeshError
from graspgrid.geometry.grid import GridSpec
from graspgrid.grippers.builtins import franka_panda
from graspgrid.objects.catalog import resolve_object, ycb_mesh_path
from graspgrid.pipeline import ChunkProcessor


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step", type=float, default=0.02)
    ap.add_argument("--level", type=int, default=2)
    ap.add_argument("objects", nargs="*", default=["025_mug", "004_sugar_box", "037_scissors", "011_banana", "024_bowl"])
    args = ap.parse_args()
    try:
        for name in args.objects:
            ycb_mesh_path(name)
    except UnreadableMeshError as e:
        print(json.dumps({"bench": "outcome_rates", "skipped": str(e)}))
        return
    spec = GridSpec(step=args.step, so3_level=args.level, chunk_size=1 << 18)
    reach = float(np.linalg.norm(franka_panda().closing_region.corners(), axis=1).max())
    out = {}
    for name in args.objects:
        obj = resolve_object(f"ycb:{name}")
        proc = ChunkProcessor(obj, spec)
        counts = {"feasible": 0, "empty": 0, "collision": 0}
        t = time.perf_counter()
        for k in range(proc.plan.num_chunks):
            c = proc.plan.chunk(k)
            o = proc.filter.classify(c.positions, c.quats)
            for code, key in enumerate(("feasible", "empty", "collision")):
                counts[key] += int(np.count_nonzero(o == code))
        dt = time.perf_counter() - t
        n = proc.plan.total
        free = int(np.prod(np.floor((obj.extents + 2 * reach) / spec.step) + 1)) * proc.plan.num_orientations
        out[name] = {
            "poses": n,
            **{f"{k}_pct": round(100 * v / n, 3) for k, v in counts.items()},
            "feasible": counts["feasible"],
            "feasible_pct_of_orientation_free_grid": round(100 * counts["feasible"] / free, 4),
            "poses_per_s": round(n / dt),
            "filter": type(proc.filter).__name__,
        }
        print(name, out[name], flush=True)
    print(json.dumps({"bench": "outcome_rates", "step": spec.step, "so3_level": spec.so3_level, "objects": out}))


if __name__ == "__main__":
    main()
