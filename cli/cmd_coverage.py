"""``graspgrid coverage``: score a sample set against a dense reference (cov1 per ε, cov2, cov3, precision).

ε values are ρ distances, in rad (ρ's unit), or with a suffix ``mm`` / ``deg`` meaning
"that many mm-or-degrees" (ρ = ω·|Δt| + arccos|⟨q,q'⟩| with 1 mm ≙ 1°): ``--eps 10mm``
is ε = 0.17453 rad. Output keys of ``cov1`` are the ε in rad.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from graspgrid.errors import SpecError
from graspgrid.evaluation import json_safe
from .common import print_json

DEFAULT_EPS = ("5mm", "10mm", "20mm")


def register(sub) -> None:
    p = sub.add_parser("coverage", help="coverage and precision of a sample set against a reference dataset")
    p.add_argument("--reference", type=Path, required=True, help="reference dataset: results directory or chunk file")
    p.add_argument("--samples", type=Path, required=True, help="samples: .npy (N,4,4) or .parquet pose table")
    p.add_argument("--eps", nargs="+", action="extend", default=None, metavar="E",
                   help="cov1 radii: rad, or '<x>mm' / '<x>deg' (1 mm == 1 deg); repeatable, or several after one "
                        "--eps; default 5mm 10mm 20mm")
    p.add_argument("--robust-eps", default=None, metavar="E", help="also report robust coverage with this robustness ε")
    p.add_argument("--gamma", type=float, default=0.5, help="robustness threshold γ of the robust set (default 0.5)")
    p.add_argument("--workers", type=int, default=-1, help="KD-tree query threads (-1: all cores)")
    p.set_defaults(func=run)


def parse_eps(text: str) -> float:
    from graspgrid.metrics import mm_deg

    t = str(text).strip().lower()
    try:
        if t.endswith("mm"):
            v = mm_deg(float(t[:-2]))
        elif t.endswith("deg"):
            v = mm_deg(float(t[:-3]))
        else:
            v = float(t)
    except ValueError:
        raise SpecError(f"not an ε (rad, or <x>mm / <x>deg): {text!r}") from None
    if not v >= 0 or v != v:
        raise SpecError(f"ε must be >= 0, got {text!r}")
    return v


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from graspgrid.metrics import GridCells, PoseIndex, coverage_report, cov1
    from graspgrid.poses_io import load_pose_set
    from graspgrid.reference import load_reference

    eps = [parse_eps(e) for e in (args.eps or DEFAULT_EPS)]
    t0 = time.perf_counter()
    ref = load_reference(args.reference)
    st, sq, success = load_pose_set(args.samples)
    grid = GridCells(ref.spec.step, ref.spec.orientations())
    out = coverage_report(ref.positions, ref.quats, st, sq, eps, grid=grid, sample_success=success,
                          workers=args.workers)
    out.update({"reference": str(args.reference), "reference_labels": ref.labels, "object_id": ref.object_id,
                "eps": eps, "samples_file": str(args.samples)})
    if args.robust_eps is not None:
        from graspgrid.robustness import GridRobustness

        re = parse_eps(args.robust_eps)
        gr = GridRobustness(ref.spec.step, ref.spec.orientations(), (ref.orientation, ref.ijk))
        keep = gr.robust_set(re, args.gamma)
        d = PoseIndex(st, sq, workers=args.workers).nearest(ref.positions[keep], ref.quats[keep], max_distance=max(eps))[0]
        out["robust"] = {"eps": re, "gamma": args.gamma, "size": int(len(keep)),
                         "coverage": {f"{e:.6g}": float(c) for e, c in zip(eps, np.atleast_1d(cov1(d, eps)))}}
    out["seconds"] = time.perf_counter() - t0
    print_json(json_safe(out))
    return 0
