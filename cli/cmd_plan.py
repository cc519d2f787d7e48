"""``graspgrid plan``: what ``graspgrid run`` with the same options would cost, before running it.

Exact: poses and chunks. Estimated from a seeded random sample of the grid, filtered and simulated for
real within ``--budget-s`` CPU-seconds (:mod:`graspgrid.planner`): feasible and held poses with 95 %
intervals, CPU-seconds per phase, result bytes, and wall time on ``--cores`` cores. A grid over the pose
limit is refused at once with its exact size and the limit (no sampling). Prints one JSON object.
"""

from __future__ import annotations

import argparse

from graspgrid.errors import SpecError
from graspgrid.job_spec import GridJobSpec
from graspgrid.planner import DEFAULT_CORES, check_plan_inputs
from graspgrid.simulation.spec import SimulationSpec

from .common import add_grid_args, add_object_args, object_from_args, print_json, spec_from_args
from .progress import add_quiet_arg, stderr_console


def _cores(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--cores must be comma-separated integers, got {text!r}") from None


def register(sub) -> None:
    p = sub.add_parser("plan", help="estimate a job's feasible / held poses, CPU-seconds, bytes and wall time before running it")
    add_object_args(p, required=False)
    p.set_defaults(object="builtin:box")
    add_grid_args(p, step=0.02, level=1, chunk_size=4096)  # graspgrid run's defaults
    p.add_argument("--no-simulate", action="store_true", help="plan a filter-only job")
    p.add_argument("--budget-s", type=float, default=30.0, help="CPU-seconds to spend sampling (default 30)")
    p.add_argument("--cores", type=_cores, default=DEFAULT_CORES, help="core counts to give wall times for (default 1,2,16,256)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample of blocks (default 0)")
    add_quiet_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from graspgrid.geometry.grid import GridPlan
    from graspgrid.planner import estimate_job
    from scheduler.jobs import MAX_JOB_POSES, grid_size

    check_plan_inputs(args.budget_s, args.cores)  # before loading anything
    if args.seed < 0:
        raise SpecError(f"--seed must be >= 0, got {args.seed}")
    console = stderr_console(args.quiet)
    obj = object_from_args(args)
    grid, grippers = spec_from_args(args)
    grid_size(obj.bounds, grid, MAX_JOB_POSES, grippers)  # JobTooLargeError at once: the exact size and the limit
    simulation = None if args.no_simulate else SimulationSpec(gripper=grid.gripper, density=obj.mass_properties.density)
    spec = GridJobSpec(obj.object_id, grid, simulation)
    console.print(f"[bold]graspgrid plan[/]: {obj.name}, sampling for up to {args.budget_s:g} CPU-s ...")
    plan = GridPlan.build(obj.bounds, grid, grid.gripper_description(grippers))
    out = estimate_job(obj, spec, budget_s=args.budget_s, seed=args.seed, cores=args.cores, grippers=grippers, plan=plan)
    print_json({"object": obj.name, **out})
    return 0
