"""``graspgrid`` command line. Each subcommand lives in its own module and registers here.

Exit codes: 0 success, 2 bad usage or bad input (a :class:`DeterministicError`),
3 a transient failure worth retrying (a :class:`RetryableError`).
"""

from __future__ import annotations

import argparse
import sys

from graspgrid.errors import DeterministicError, GraspGridError, RetryableError

from . import (
    cmd_coverage,
    cmd_evaluate,
    cmd_export,
    cmd_filter,
    cmd_grasps,
    cmd_grid,
    cmd_gripper,
    cmd_plan,
    cmd_run,
    cmd_sample,
    cmd_score,
    cmd_select,
    cmd_serve,
    cmd_simulate,
    cmd_view,
)
from .common import DEFAULT_GRIPPER, Parser

COMMANDS = [
    cmd_grid,
    cmd_filter,
    cmd_plan,
    cmd_run,
    cmd_simulate,
    cmd_serve,
    cmd_sample,
    cmd_coverage,
    cmd_evaluate,
    cmd_score,
    cmd_export,
    cmd_view,
    cmd_select,
    cmd_gripper,
    cmd_grasps,
]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="graspgrid",
        description=f"Dense SE(3) grasp grids of parallel-jaw grippers (default {DEFAULT_GRIPPER}; any built-in or a "
        "gripper file with --gripper): enumerate, filter, simulate, evaluate, export.",
        epilog="Every subcommand takes -q/--quiet; --job ID names a job, --store DIR|URI the results store "
        "(default ./results), --ledger PATH the job ledger (default <store>/ledger.sqlite).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DeterministicError as e:
        print(f"graspgrid {args.command}: error: {e}", file=sys.stderr)
        return 2
    except RetryableError as e:
        print(f"graspgrid {args.command}: transient error (retry may succeed): {e}", file=sys.stderr)
        return 3
    except GraspGridError as e:  # pragma: no cover - every error is one of the two kinds
        print(f"graspgrid {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
