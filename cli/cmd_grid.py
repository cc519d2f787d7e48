"""``graspgrid so3`` and ``graspgrid grid-size``: the grid itself."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from graspgrid.geometry.grid import GridPlan
from graspgrid.geometry.so3 import CONVENTIONS, YERSHOVA, nominal_resolution, so3_grid

from .common import add_grid_args, add_no_effect_option, add_object_args, object_from_args, print_json, spec_from_args
from .progress import QUIET_NOOP_HELP, add_quiet_arg


def register(sub) -> None:
    p = sub.add_parser("so3", help="write the Hopf-fibration SO(3) grid as an (N,4) .npy of quaternions w,x,y,z")
    p.add_argument("--level", type=int, required=True, help="level L >= 0: 72*8^L rotations")
    p.add_argument("--out", type=Path, required=True, help="output .npy file")
    p.add_argument(
        "--convention",
        choices=CONVENTIONS,
        default=YERSHOVA,
        help="component order: yershova (default: row o is the paper's orientation o) or legacy",
    )
    add_quiet_arg(p, help=QUIET_NOOP_HELP)
    p.set_defaults(func=run_so3)

    p = sub.add_parser("grid-size", help="print the size of an object's grasp grid (poses, chunks)")
    add_object_args(p, density=False)  # the grid depends on the geometry only
    add_no_effect_option(p, "--density", "grid-size", type=float, metavar="KG_M3")
    add_grid_args(p)
    add_quiet_arg(p, help=QUIET_NOOP_HELP)
    p.set_defaults(func=run_grid_size)


def run_so3(args: argparse.Namespace) -> int:
    q = so3_grid(args.level, args.convention)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.save(args.out, np.array(q))
    print(f"wrote {len(q)} quaternions (w,x,y,z), nominal resolution {math.degrees(nominal_resolution(args.level)):.3g} deg, to {args.out}")
    return 0


def run_grid_size(args: argparse.Namespace) -> int:
    obj = object_from_args(args)
    spec, grippers = spec_from_args(args)
    plan = GridPlan.build(obj.bounds, spec, spec.gripper_description(grippers))
    print_json(
        {
            "object": obj.name,
            "object_id": obj.object_id,
            "grid_hash": spec.content_hash(),
            "orientations": plan.num_orientations,
            "poses": plan.total,
            "chunks": plan.num_chunks,
            "mean_positions_per_orientation": float(plan.positions_per_orientation().mean()),
        }
    )
    return 0
