"""``graspgrid run``: the built-in default job, and ``graspgrid fetch-ycb``.

The default job grids the built-in 5 x 5 x 10 cm box at 1 cm / L = 1 (576
orientations), filters every chunk and writes the chunk files under ``--out``,
then prints a summary. It runs in-process until the distributed service
exists; the same :class:`~graspgrid.pipeline.ChunkProcessor` is what the Ray
workers call.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from ..catalog import CACHE_YCB, YCB_VIDEO_OBJECTS
from ..pipeline import ChunkProcessor
from .common import add_grid_args, add_object_args, object_from_args, print_json, spec_from_args

DEFAULT_OUT = Path("results")


def register(sub) -> None:
    p = sub.add_parser("run", help="run the default job (built-in box, coarse grid) and print a summary")
    add_object_args(p, required=False)
    p.set_defaults(object="builtin:box")
    add_grid_args(p, step=0.01, level=1, chunk_size=16384)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results directory (default ./results)")
    p.set_defaults(func=run)

    p = sub.add_parser("fetch-ycb", help="download YCB object meshes into the local YCB directory")
    p.add_argument("names", nargs="*", help=f"object names (default: the paper's 21, e.g. {YCB_VIDEO_OBJECTS[13]})")
    p.add_argument("--dest", type=Path, default=CACHE_YCB, help=f"destination (default {CACHE_YCB})")
    p.set_defaults(func=run_fetch)


def run(args: argparse.Namespace) -> int:
    console = Console(stderr=True)
    obj = object_from_args(args)
    spec = spec_from_args(args)
    proc = ChunkProcessor(obj, spec)
    n = proc.plan.num_chunks
    console.print(
        f"[bold]graspgrid run[/]: {obj.name} ({obj.object_id}), {proc.plan.total:,} poses "
        f"({proc.plan.num_orientations} orientations x {spec.step * 1000:g} mm lattice) in {n} chunks"
    )
    totals = {"feasible": 0, "empty": 0, "collision": 0}
    t0 = time.perf_counter()
    with Progress(
        TextColumn("filtering"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), console=console
    ) as progress:
        task = progress.add_task("chunks", total=n)
        for k in range(n):
            s = proc.process(k, args.out)
            for key, v in s.counts.items():
                totals[key] += v
            progress.advance(task)
    wall = time.perf_counter() - t0
    poses = sum(totals.values())
    where = (args.out / f"object_id={obj.object_id}" / f"grid_hash={spec.content_hash()}").resolve()
    console.print(
        f"done in {wall:.1f} s: {totals['feasible']:,} feasible ({100 * totals['feasible'] / poses:.2f} %), "
        f"{totals['collision']:,} collision, {totals['empty']:,} empty\nresults: {where}"
    )
    print_json(
        {
            "object": obj.name,
            "object_id": obj.object_id,
            "grid_hash": spec.content_hash(),
            "grid": spec.to_dict(),
            "poses": poses,
            "chunks": n,
            "counts": totals,
            "seconds": round(wall, 3),
            "results": str(where),
        }
    )
    return 0


def run_fetch(args: argparse.Namespace) -> int:
    from ..ycb import fetch_ycb

    for name in args.names or YCB_VIDEO_OBJECTS:
        print(fetch_ycb(name, args.dest))
    return 0
