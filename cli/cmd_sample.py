"""``graspgrid sample``: draw N feasible grasps from one of the paper's samplers."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspgrid.errors import SpecError

from .common import DEFAULT_GRIPPER, add_object_args, gripper_from_args, object_from_args, print_json
from .progress import CommandProgress, add_quiet_arg


def register(sub) -> None:
    p = sub.add_parser("sample", help="draw N feasible grasps from a sampler (uniform, zhou, approach, antipodal)")
    add_object_args(p)
    add_sampler_args(p)
    p.add_argument("--n", type=int, required=True, help="number of feasible samples to write")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--max-attempts", type=int, default=None, help="give up after this many candidates")
    p.add_argument(
        "--gripper",
        default=DEFAULT_GRIPPER,
        metavar="NAME|FILE",
        help=f"gripper to sample for: a built-in or a gripper file (default {DEFAULT_GRIPPER})",
    )
    p.add_argument("--out", type=Path, required=True, help=".npy ((N,4,4) poses) or .parquet (chunk schema)")
    add_quiet_arg(p)
    p.set_defaults(func=run)


def add_sampler_args(p) -> None:
    """--sampler NAME and repeatable --param KEY=VALUE (the paper's parameter names)."""
    p.add_argument("--sampler", required=True, help="uniform | zhou | approach | antipodal")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="sampler parameter, names as in the paper: alpha, beta (rad, 'pi/6' allowed), s_min [m], "
        "spacing [m] (zhou), qmc=none|sobol|halton (repeatable)",
    )


def parse_params(items: list[str], sampler: str) -> dict[str, float | str]:
    """--param KEY=VALUE items -> parsed parameters of ``sampler`` (graspgrid.samplers.params grammar); SpecError if bad."""
    from graspgrid.samplers import sampler_params

    out = {}
    for item in items:
        if "=" not in item:
            raise SpecError(f"--param takes KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return sampler_params(sampler, out)


def run(args: argparse.Namespace) -> int:
    from graspgrid.filtering import make_filter
    from graspgrid.io.poses_io import write_samples
    from graspgrid.samplers import draw_feasible, make_sampler

    params = parse_params(args.param, args.sampler)  # before loading the object
    if args.n < 1:
        raise SpecError(f"--n must be >= 1, got {args.n}")
    if args.out.suffix.lower() not in (".npy", ".parquet"):
        raise SpecError(f"{args.out}: --out must end in .npy or .parquet")
    ref, grippers = gripper_from_args(args)  # SpecError for an unknown gripper, before loading the object
    gripper = grippers.resolve(ref)
    obj = object_from_args(args)
    sampler = make_sampler(args.sampler, obj, gripper, seed=args.seed, params=params)
    with CommandProgress("sample", args.n, unit="samples", quiet=args.quiet) as progress:
        feasibility = make_filter(obj, gripper, poses="scattered")
        res = draw_feasible(sampler, feasibility, args.n, max_attempts=args.max_attempts, progress=progress.update)
    meta = {
        "sampler": sampler.name,
        "params": sampler.params,
        "seed": args.seed,
        "n": args.n,
        "gripper": ref,
        "gripper_name": gripper.name,
        "attempts": res.attempts,
        "object_id": obj.object_id,
        "object": obj.name,
    }
    write_samples(args.out, res.positions, res.quats, meta)
    print_json(
        {
            **meta,
            "classified": res.classified,
            "seconds": res.seconds,
            "cpu_seconds": res.cpu_seconds,
            "feasible_per_cpu_second": args.n / res.cpu_seconds if res.cpu_seconds else None,
            "out": str(args.out),
        }
    )
    return 0
