"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import sys

from graspgrid.catalog import resolve_object
from graspgrid.errors import ChunkRangeError
from graspgrid.grid import DEFAULT_CHUNK_SIZE, DEFAULT_LEVEL, DEFAULT_STEP, GridSpec
from graspgrid.objects import DEFAULT_DENSITY, GraspObject


def add_object_args(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument(
        "--object",
        required=required,
        metavar="REF",
        help="mesh file (OBJ/STL/PLY/GLB/OFF), ycb:<name> (e.g. ycb:025_mug) or builtin:box",
    )
    p.add_argument("--scale", type=float, default=None, help="multiply the mesh by this to get metres (skips the size check)")
    p.add_argument("--density", type=float, default=DEFAULT_DENSITY, help="object density [kg/m^3] (default 150)")


def add_grid_args(p: argparse.ArgumentParser, *, step=DEFAULT_STEP, level=DEFAULT_LEVEL, chunk_size=DEFAULT_CHUNK_SIZE) -> None:
    p.add_argument("--step", type=float, default=step, help=f"lattice spacing [m] (default {step})")
    p.add_argument("--level", type=int, default=level, help=f"SO(3) Hopf grid level L, 72*8^L rotations (default {level})")
    p.add_argument("--chunk-size", type=int, default=chunk_size, help=f"grasp ids per chunk (default {chunk_size})")
    add_gripper_arg(p)


def add_gripper_arg(p: argparse.ArgumentParser, default: str | None = "franka_panda") -> None:
    p.add_argument(
        "--gripper",
        default=default,
        metavar="NAME|FILE",
        help="built-in gripper (franka_panda, franka_panda_boxes, robotiq_2f85, umi_gripper) or a gripper file (.yaml)"
        + (f" (default {default})" if default else ""),
    )


def object_from_args(args) -> GraspObject:
    return resolve_object(args.object, scale=args.scale, density=args.density)


def spec_from_args(args) -> GridSpec:
    return GridSpec(step=args.step, so3_level=args.level, chunk_size=args.chunk_size, gripper=args.gripper)


def parse_chunk_selection(chunks: list[str] | None, all_chunks: bool, num_chunks: int) -> list[int]:
    """``["3", "10:20"]`` -> [3, 10, ..., 19]; validated against the grid's chunk count."""
    if all_chunks:
        return list(range(num_chunks))
    if not chunks:
        raise ChunkRangeError("select chunks with --chunk K, --chunk START:STOP or --all")
    out: list[int] = []
    for item in chunks:
        try:
            if ":" in item:
                a, b = item.split(":", 1)
                start, stop = int(a or 0), int(b) if b else num_chunks
                out.extend(range(start, stop))
            else:
                out.append(int(item))
        except ValueError:
            raise ChunkRangeError(f"not a chunk number or START:STOP range: {item!r}") from None
    bad = [k for k in out if not 0 <= k < num_chunks]
    if bad:
        raise ChunkRangeError(f"chunk {bad[0]} out of range: this grid has chunks 0..{num_chunks - 1}")
    return sorted(set(out))


def print_json(obj) -> None:
    json.dump(obj, sys.stdout, sort_keys=True)
    sys.stdout.write("\n")
