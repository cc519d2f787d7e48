"""``graspgrid coverage``: score a sample set against a dense reference (cov1 per ε, cov2, cov3, precision).

ρ = ω·|Δt| + arccos|⟨q,q'⟩| [rad] with ``--omega``: ``paper`` (default, π/360 rad per
mm: 1 mm of translation ≙ a pure rotation by 1°), ``graspgrid-v1`` (π/180 rad per mm:
1 mm ≙ 1° of the arccos term), or a number [rad/m]. ε values are ρ distances in rad, or
with a suffix ``mm`` / ``deg``: the ρ of a pure translation of that many mm under the
chosen ω (``--eps 10mm`` is 0.0872665 rad under ``paper``). Output keys of ``cov1`` are
the ε in rad; ``cov2`` / ``cov3`` are the paper's (exp of minus the largest / the mean
nearest-sample distance of R), ``cell_coverage`` / ``assignment_coverage`` this
project's grid-cell and nearest-assignment coverages; with ``--robust-eps`` the same
coverages against robust_{ε,γ}(R).

The reference R is ``--reference PATH`` — a results directory or chunk file, or a file
``graspgrid export`` wrote (ACRONYM ``.h5``, GraspGen ``.json``, ``.npz``; it records its grid)
— or ``--job ID [--store DIR] [--ledger PATH]``, a finished grid job of a results store.
``--samples`` is a ``.npy`` (N,4,4), a Parquet pose table or an export file
(:mod:`cli.grasp_files`). Without ``--eps`` the radii come from the reference as in
``graspgrid evaluate``: 1× and 2× its resolution ω·step + (60°/2^L)/2
(:func:`graspgrid.scoring.evaluation.default_eps`); ``eps_source`` says so.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from graspgrid.scoring.evaluation import json_safe

from .common import add_job_arg, add_ledger_arg, add_store_arg, print_json
from .progress import QUIET_NOOP_HELP, add_quiet_arg

EPS_FROM_REFERENCE = "1x and 2x the reference's resolution, omega*step + (60°/2^L)/2"
OMEGA_HELP = (
    "ρ's weight ω: 'paper' (default; π/360 rad/mm, 1 mm == a 1° rotation), 'graspgrid-v1' (π/180 rad/mm, "
    "1 mm == 1° of arccos|<q,q'>|) or a number [rad/m]"
)


def add_metric_args(p, *, eps_default: str) -> None:
    """The ρ arguments coverage and evaluate share: --eps (cov1 radii), --omega, --robust-eps, --gamma."""
    p.add_argument(
        "--eps",
        nargs="+",
        action="extend",
        default=None,
        metavar="E",
        help="cov1 radii: rad, or '<x>mm' / '<x>deg' (the ρ of x mm under --omega); repeatable, or "
        f"several after one --eps; default {eps_default}",
    )
    p.add_argument("--omega", default="paper", help=OMEGA_HELP)
    p.add_argument("--robust-eps", default=None, metavar="E", help="also report robust coverage with this robustness ε")
    p.add_argument("--gamma", type=float, default=0.5, help="robustness threshold γ of the robust set (default 0.5)")


def register(sub) -> None:
    p = sub.add_parser("coverage", help="coverage and precision of a sample set against a reference dataset")
    ref = p.add_mutually_exclusive_group(required=True)
    ref.add_argument(
        "--reference",
        type=Path,
        metavar="PATH",
        help="reference: a results directory or chunk file, or an export file (.h5 ACRONYM, .json GraspGen, .npz)",
    )
    add_job_arg(ref, "reference: a finished grid job in --store", required=False)
    add_store_arg(p, help="results store of --job (default ./results)")
    add_ledger_arg(p, help="ledger of --job, only to tell an unfinished job (default <store>/ledger.sqlite)")
    p.add_argument(
        "--samples", type=Path, required=True, help="samples: .npy (N,4,4), .parquet pose table, or an export file (.h5, .json, .npz)"
    )
    add_metric_args(p, eps_default=EPS_FROM_REFERENCE)
    p.add_argument("--workers", type=int, default=-1, help="KD-tree query threads (-1: all cores)")
    add_quiet_arg(p, help=QUIET_NOOP_HELP)
    p.set_defaults(func=run)


def load_reference_of(args):
    """The reference set of ``--reference PATH`` or ``--job ID`` (see the module docstring)."""
    from graspgrid.scoring.reference import load_reference

    from .grasp_files import export_reference, is_export_file, read_export

    if args.job is not None:
        from graspgrid.io.results_store import ResultsStore
        from graspgrid.scoring.reference import reference_from_chunks
        from graspgrid.scoring.selection import manifest_chunks

        from .cmd_export import job_manifest

        store = ResultsStore(args.store)
        m = job_manifest(store, args.job, ledger=args.ledger)
        return reference_from_chunks(manifest_chunks(m, lambda relpath: store.read_chunk_bytes(args.job, relpath)), f"job {args.job}")
    if is_export_file(args.reference):
        return export_reference(read_export(args.reference))
    return load_reference(args.reference)


def load_samples(path: Path):
    """(positions (N,3), quats (N,4), success (N,) bool or None) of a pose file or an export file."""
    from graspgrid.io.poses_io import load_pose_set

    from .grasp_files import is_export_file, read_export

    if is_export_file(path):
        ex = read_export(path)
        return (*ex.poses(), ex.success())
    return load_pose_set(path)


def reference_eps(ref, omega: float) -> tuple[list[float], str]:
    """The default cov1 radii of a reference and how they were derived: :func:`graspgrid.scoring.evaluation.default_eps`."""
    from graspgrid.scoring.evaluation import default_eps

    eps, source = default_eps(ref.spec.step, ref.spec.so3_level, omega)
    return list(eps), source


def parse_eps(text: str, omega: float | None = None) -> float:
    """ε [rad] from 'rad', '<x>mm', '<x>deg' or '<x> mm-deg' (the ρ of x mm of translation under ``omega``, default the
    paper's): :func:`graspgrid.scoring.metrics.parse_eps`, which the REST ``eps`` fields use too."""
    from graspgrid.scoring.metrics import parse_eps as parse

    return parse(text, omega)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from graspgrid.scoring.metrics import GridCells, PoseIndex, cov1, cov2_from_distances, cov3_from_distances, coverage_report, omega_value

    omega = omega_value(args.omega)
    eps = [parse_eps(e, omega) for e in args.eps] if args.eps else None  # None: from the reference
    t0 = time.perf_counter()
    ref = load_reference_of(args)
    st, sq, success = load_samples(args.samples)
    eps_source = "given"
    if eps is None:
        eps, eps_source = reference_eps(ref, omega)
    grid = GridCells(ref.spec.step, ref.spec.orientations())
    out = coverage_report(ref.positions, ref.quats, st, sq, eps, omega=omega, grid=grid, sample_success=success, workers=args.workers)
    out.update(
        {
            "reference": str(args.reference) if args.job is None else f"job {args.job}",
            "reference_labels": ref.labels,
            "object_id": ref.object_id,
            "eps": eps,
            "eps_source": eps_source,
            "samples_file": str(args.samples),
        }
    )
    if args.robust_eps is not None:
        from graspgrid.scoring.robustness import robust_reference

        re = parse_eps(args.robust_eps, omega)
        rp, rq, _, _ = robust_reference(ref.spec.step, ref.spec.orientations(), ref.orientation, ref.ijk, re, args.gamma, omega=omega)
        d = PoseIndex(st, sq, omega=omega, workers=args.workers).nearest(rp, rq)[0]
        out["robust"] = {
            "eps": re,
            "gamma": args.gamma,
            "size": int(len(rp)),
            "coverage": {f"{e:.6g}": float(c) for e, c in zip(eps, np.atleast_1d(cov1(d, eps)))},
            "cov2": cov2_from_distances(d),
            "cov3": cov3_from_distances(d),
        }
    out["seconds"] = time.perf_counter() - t0
    print_json(json_safe(out))
    return 0
