"""``graspgrid select``: a few diverse, robust grasps of a finished job for a real robot (the paper's Sec. 5).

``graspgrid select --job JOB --robust-eps E [--gamma G] [--n 100] [--k 5] [--support stable-pose|none]
[--omega paper] [--store DIR] [--ledger PATH] --out DIR`` reads the job's manifest and successful grasps from the results
store, takes robust_{ε,γ}(R), spreads ``n`` of them by farthest-point sampling under ρ, removes those whose
open gripper reaches below the table when the object rests in its most probable stable pose, and chooses
``k`` diverse survivors (:mod:`graspgrid.scoring.selection`). Writes ``selection.parquet`` (chunk-schema rows +
``rank``, ``robustness``, ``rho_to_nearest_chosen``), ``selection.h5`` (ACRONYM layout) and
``selection.png`` into ``--out``; prints a JSON summary. ε as in ``graspgrid coverage`` (rad, or
``<x>mm`` under ``--omega``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from graspgrid.errors import SpecError

from .cmd_coverage import OMEGA_HELP, parse_eps
from .common import add_job_arg, add_ledger_arg, add_store_arg, print_json
from .progress import add_quiet_arg


def register(sub) -> None:
    p = sub.add_parser("select", help="choose k diverse robust grasps of a job for a real robot (ACRONYM h5, PNG)")
    add_job_arg(p, "id of a finished, simulated grid job")
    p.add_argument("--robust-eps", required=True, metavar="E", help="robustness radius ε: rad, or '<x>mm' / '<x>deg'")
    p.add_argument("--gamma", type=float, default=0.5, help="robust set threshold γ (default 0.5)")
    p.add_argument("--n", type=int, default=100, help="robust grasps spread by farthest-point sampling (default 100)")
    p.add_argument("--k", type=int, default=5, help="grasps to choose from those that clear the support (default 5)")
    p.add_argument(
        "--support",
        default="stable-pose",
        help="stable-pose (default: the object rests on z = 0 in its most probable stable pose; grasps reaching below are removed) or none",
    )
    p.add_argument("--omega", default="paper", help=OMEGA_HELP)
    add_store_arg(p)
    add_ledger_arg(p, help="ledger, read to tell an unfinished job (default <store>/ledger.sqlite)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    add_quiet_arg(p, help="accepted by every command; select shows no progress (warnings and errors still print): a no-op")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.io.object_store import load_stored_object
    from graspgrid.io.results_store import ResultsStore
    from graspgrid.scoring.metrics import omega_value
    from graspgrid.scoring.selection import SelectionSpec, job_grasps, manifest_chunks, select_grasps, write_selection

    from .cmd_export import job_manifest

    omega = omega_value(args.omega)
    spec = SelectionSpec(
        robust_eps=parse_eps(args.robust_eps, omega), gamma=args.gamma, n=args.n, k=args.k, support=args.support, omega=omega
    )  # bad input fails before any reading
    store = ResultsStore(args.store)
    m = job_manifest(store, args.job, ledger=args.ledger)
    job_spec = m["spec"]
    if job_spec.get("simulation") is None:
        raise SpecError(f"job {args.job} was not simulated: grasp selection needs its simulation labels")
    if m["state"] != "succeeded":
        print(
            f"graspgrid select: warning: job {args.job} ended {m['state']}: selecting from its "
            f"{m['chunks_committed']} of {m['num_chunks']} committed chunks",
            file=sys.stderr,
        )
    grasps = job_grasps(manifest_chunks(m, lambda relpath: store.read_chunk_bytes(args.job, relpath)), f"job {args.job}")
    obj = load_stored_object(store, job_spec["object_id"])
    gripper = GridSpec.from_dict(job_spec["grid"]).gripper_description(store.grippers)
    sel = select_grasps(grasps, obj.mesh, gripper, spec)
    paths = write_selection(
        args.out, sel, grasps, obj, gripper, simulation_spec=job_spec["simulation"], grid_spec=job_spec["grid"], job_id=args.job
    )
    print_json(
        {
            "job_id": args.job,
            **sel.summary(),
            **paths,
            "rho_to_nearest_chosen": [float(v) if v != float("inf") else None for v in sel.nearest_chosen],
            "robustness": [float(v) for v in sel.robustness],
        }
    )
    return 0
