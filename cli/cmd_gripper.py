"""``graspgrid gripper list|show|check``: the gripper descriptions (built-in or from a gripper file).

* ``list``: one JSON line, the built-ins with their kinematics, opening and content hash.
* ``show NAME|FILE --out PNG``: write the picture of a gripper (front, side and isometric views;
  :mod:`graspgrid.grippers.figure`).
* ``check FILE``: validate a gripper file and print its summary as one JSON line
  (:func:`graspgrid.grippers.summary.gripper_summary`); a bad file exits 2 with the message that
  names the offending field.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from graspgrid.errors import SpecError
from graspgrid.grippers import builtin_gripper, builtin_names, gripper_from_file, gripper_from_text, is_builtin
from graspgrid.grippers.description import GripperDescription

from .common import DEFAULT_GRIPPER, print_json
from .progress import QUIET_NOOP_HELP, add_quiet_arg


def register(sub) -> None:
    p = sub.add_parser("gripper", help="list, draw or check gripper descriptions")
    gsub = p.add_subparsers(dest="gripper_command", required=True, metavar="ACTION")

    q = gsub.add_parser("list", help="the built-in grippers (one JSON line)")
    add_quiet_arg(q, help=QUIET_NOOP_HELP)
    q.set_defaults(func=run_list)

    q = gsub.add_parser("show", help="write a PNG of a gripper: parts per body, pads, TCP, closing region, frame axes")
    q.add_argument("gripper", metavar="NAME|FILE", help=f"a built-in ({', '.join(builtin_names())}) or a gripper file (.yaml)")
    q.add_argument("--out", type=Path, required=True, help="output PNG")
    q.add_argument("--dpi", type=int, default=110, help="resolution (default 110: a 1760 x 792 pixel image)")
    add_quiet_arg(q, help=QUIET_NOOP_HELP)
    q.set_defaults(func=run_show)

    q = gsub.add_parser("check", help="validate a gripper file and print its summary (exit 2 naming the bad field)")
    q.add_argument("file", type=Path, metavar="FILE", help="gripper file (YAML; a built-in name is accepted too)")
    add_quiet_arg(q, help=QUIET_NOOP_HELP)
    q.set_defaults(func=run_check)


def run_list(args: argparse.Namespace) -> int:
    rows = []
    for name in builtin_names():
        g = builtin_gripper(name)
        rows.append(
            {
                "name": name,
                "kinematics": g.kinematics,
                "max_opening": round(g.max_opening, 6),
                "parts": len(g.collision_parts),
                "hash": g.content_hash(),
                "default": name == DEFAULT_GRIPPER,
            }
        )
    print_json({"grippers": rows})
    return 0


def _read_gripper_file(path: Path) -> GripperDescription:
    """The description in ``path`` whatever its suffix (or the built-in of that name); SpecError if bad."""
    if path.is_file():
        if path.suffix.lower() in (".yaml", ".yml"):
            return gripper_from_file(path)
        return gripper_from_text(path.read_bytes(), base_dir=path.resolve().parent)
    if is_builtin(str(path)):
        return builtin_gripper(str(path))
    if path.suffix.lower() in (".yaml", ".yml") or len(path.parts) > 1:
        raise SpecError(f"gripper file {str(path)!r} does not exist")
    raise SpecError(f"unknown gripper {str(path)!r}: not a built-in ({', '.join(builtin_names())}) and no such gripper file")


def run_show(args: argparse.Namespace) -> int:
    from graspgrid.grippers.figure import write_gripper_figure

    ref = args.gripper
    desc = _read_gripper_file(Path(ref))
    if args.out.suffix.lower() != ".png":
        raise SpecError(f"--out {str(args.out)!r}: the picture is a PNG (name it .png)")
    out = write_gripper_figure(desc, args.out, dpi=args.dpi)
    print_json({"gripper": desc.name, "hash": desc.content_hash(), "out": str(out), "bytes": out.stat().st_size})
    return 0


def run_check(args: argparse.Namespace) -> int:
    from graspgrid.grippers.summary import gripper_summary

    desc = _read_gripper_file(args.file)
    print_json({"file": str(args.file), "valid": True, **gripper_summary(desc)})
    return 0
