"""``graspgrid filter``: filter chunks of an object's grid and write their Parquet files."""

from __future__ import annotations

import argparse
from pathlib import Path

from graspgrid.pipeline import ChunkProcessor

from .common import add_grid_args, add_object_args, object_from_args, parse_chunk_selection, print_json, spec_from_args
from .progress import CommandProgress, add_quiet_arg


def register(sub) -> None:
    p = sub.add_parser("filter", help="classify grid poses (collision / empty / feasible) chunk by chunk")
    add_object_args(p)
    add_grid_args(p)
    p.add_argument("--chunk", action="append", metavar="K|START:STOP", help="chunk number or range (repeatable)")
    p.add_argument("--all", action="store_true", help="every chunk of the grid")
    p.add_argument("--out", type=Path, required=True, help="results directory")
    p.add_argument("--include-rejected", action="store_true", help="write collision/empty rows too (default: feasible only)")
    add_quiet_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    obj = object_from_args(args)
    spec, grippers = spec_from_args(args)
    proc = ChunkProcessor(obj, spec, include_rejected=args.include_rejected, grippers=grippers)
    chunks = parse_chunk_selection(args.chunk, args.all, proc.plan.num_chunks)
    totals = {"feasible": 0, "empty": 0, "collision": 0}
    seconds = 0.0
    with CommandProgress("filter", len(chunks), quiet=args.quiet) as progress:
        for k in chunks:
            s = proc.process(k, args.out)
            for key, v in s.counts.items():
                totals[key] += v
            seconds += s.filter_seconds
            progress.advance(note=f"chunk {k}: {s.poses} poses, {s.counts['feasible']} feasible")
    n = sum(totals.values())
    print_json(
        {
            "object": obj.name,
            "object_id": obj.object_id,
            "grid_hash": proc.spec.content_hash(),
            "chunks": len(chunks),
            "poses": n,
            "counts": totals,
            "feasible_fraction": totals["feasible"] / n if n else 0.0,
            "poses_per_second": n / seconds if seconds else None,
        }
    )
    return 0
