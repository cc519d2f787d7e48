"""Grid sizes of the 21 YCB-Video objects at 5 mm / L = 3, next to the paper's ~317 billion.

Usage: python bench/grid_sizes.py [--objects NAME ...]  (default: all 21; the paper's total is for all 21)
Prints a Markdown table, then (last line) one JSON object. Needs ../shared/data/ycb (or GRASPGRID_YCB_DIR);
without it the JSON line says ``skipped``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from graspgrid.errors import UnreadableMeshError
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.grippers.builtins import franka_panda
from graspgrid.objects.catalog import YCB_VIDEO_OBJECTS, resolve_object, ycb_mesh_path

PAPER_TOTAL = 317e9  # Eppner et al. 2019: "about 317 billion grasps" for the 21 objects


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=list(YCB_VIDEO_OBJECTS), help="YCB object names")
    args = ap.parse_args()
    try:
        for name in args.objects:
            ycb_mesh_path(name)
    except UnreadableMeshError as e:
        print(json.dumps({"bench": "grid_sizes", "skipped": str(e)}))
        return
    spec = GridSpec(step=0.005, so3_level=3)
    g = franka_panda()
    reach = float(np.linalg.norm(g.closing_region.corners(), axis=1).max())
    rows, total, total_sphere = [], 0, 0
    for name in args.objects:
        obj = resolve_object(f"ycb:{name}")
        plan = GridPlan.build(obj.bounds, spec)
        # orientation-free bound: the object's AABB grown by the closing region's reach from the hand origin
        sphere = int(np.prod(np.floor((obj.extents + 2 * reach) / spec.step) + 1)) * plan.num_orientations
        rows.append((name, plan.total, sphere))
        total += plan.total
        total_sphere += sphere
    print("| object | poses (per-orientation bound) | poses (orientation-free bound) |")
    print("| --- | ---: | ---: |")
    for name, n, s in rows:
        print(f"| {name} | {n:,} | {s:,} |")
    print(f"| **total ({len(rows)})** | **{total:,}** | **{total_sphere:,}** |")
    print(f"| paper (21 objects) | ≈ {PAPER_TOTAL:,.0f} | |")
    print(
        json.dumps(
            {
                "bench": "grid_sizes",
                "step": spec.step,
                "so3_level": spec.so3_level,
                "total": total,
                "total_orientation_free": total_sphere,
                "paper_total": PAPER_TOTAL,
                "per_object": {n: c for n, c, _ in rows},
            }
        )
    )


if __name__ == "__main__":
    main()
