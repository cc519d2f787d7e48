"""Argument helpers shared by the subcommands: one spelling of each thing across the CLI.

* ``--job ID`` names a job (:func:`add_job_arg`), ``--store DIR|URI`` the results store
  (:func:`add_store_arg`, default ``./results``), ``--ledger PATH`` the SQLite job ledger
  (:func:`add_ledger_arg`; default ``<store>/ledger.sqlite`` for every command and for
  ``graspgrid serve`` on a local store: :func:`default_ledger`).
* ``-q/--quiet`` is accepted by every subcommand (:func:`cli.progress.add_quiet_arg`).
* Old spellings keep working for one release: :func:`add_deprecated_alias` (an option that
  stores into the new option's dest) and :func:`add_legacy_positional` print
  ``graspgrid: <old> is deprecated, use <new>`` once on stderr. :class:`Parser` checks
  them after parsing (the old and the new spelling must agree) and the options that are
  required under any of their spellings (:func:`require`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from urllib.parse import unquote, urlsplit

from graspgrid.errors import ChunkRangeError, SpecError
from graspgrid.geometry.grid import DEFAULT_CHUNK_SIZE, DEFAULT_LEVEL, DEFAULT_STEP, GridSpec
from graspgrid.grippers.builtins import GRIPPER_ID, is_builtin
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver
from graspgrid.objects.catalog import resolve_object
from graspgrid.objects.mesh import DEFAULT_DENSITY, GraspObject

DEFAULT_STORE = "results"  # the results store every command defaults to: ./results
LEDGER_NAME = "ledger.sqlite"  # the default ledger: <store>/ledger.sqlite (run, evaluate, serve on a local store)

_ALIASED = "_graspgrid_deprecated"  # namespace attribute: {dest: (old spelling, new spelling, value)}
_WARNED = "_graspgrid_warned"  # namespace attribute: the deprecations already reported in this parse


class Parser(argparse.ArgumentParser):
    """The CLI's ArgumentParser (the top level's and, through ``add_subparsers``, every subcommand's).

    After a (sub)command's arguments are parsed it takes a deprecated positional out of the
    leftovers (:func:`add_legacy_positional`), refuses an old spelling that disagrees with the
    new one given too, and reports the options :func:`require` named that no spelling gave.
    """

    def parse_known_args(self, args=None, namespace=None):
        ns, extras = super().parse_known_args(args, namespace)
        legacy = self.__dict__.get("_graspgrid_legacy")
        if legacy is not None:
            extras = _take_legacy_positional(self, ns, list(extras), *legacy)
        for dest, (old, new, value) in getattr(ns, _ALIASED, {}).items():
            if getattr(ns, dest, None) != value:
                self.error(f"{old} (deprecated) and {new} give different values: use {new} only")
        missing = [flag for dest, flag in self.__dict__.get("_graspgrid_required", ()) if getattr(ns, dest, None) is None]
        if missing:
            self.error(f"the following arguments are required: {', '.join(missing)}")
        return ns, extras


def warn_deprecated(namespace, old: str, message: str) -> None:
    """``graspgrid: <message>`` on stderr, once per parse for each deprecated spelling ``old``."""
    warned = getattr(namespace, _WARNED, None)
    if warned is None:
        warned = set()
        setattr(namespace, _WARNED, warned)
    if old not in warned:
        warned.add(old)
        print(f"graspgrid: {message}", file=sys.stderr)


class _DeprecatedAlias(argparse.Action):
    """An old spelling of an option: stores into the new option's dest and warns once."""

    def __init__(self, option_strings, dest, *, new: str, new_default=None, **kwargs):
        kwargs["help"] = argparse.SUPPRESS
        kwargs["default"] = argparse.SUPPRESS  # the new option's default stands
        super().__init__(option_strings, dest, **kwargs)
        self.new, self.new_default = new, new_default

    def __call__(self, parser, namespace, values, option_string=None):
        old = option_string or self.option_strings[0]
        warn_deprecated(namespace, old, f"{old} is deprecated, use {self.new}")
        aliased = getattr(namespace, _ALIASED, None)
        if aliased is None:
            aliased = {}
            setattr(namespace, _ALIASED, aliased)
        current = getattr(namespace, self.dest, None)
        if self.dest not in aliased and current not in (None, self.new_default, values):  # the new spelling came first
            parser.error(f"{old} (deprecated) and {self.new} give different values: use {self.new} only")
        aliased[self.dest] = (old, self.new, values)  # Parser checks a new spelling that comes after
        setattr(namespace, self.dest, values)


def add_deprecated_alias(p: argparse.ArgumentParser, old: str, new: str, dest: str, **kwargs) -> None:
    """Accept ``old`` (hidden from --help) as a deprecated spelling of option ``new`` (stored in ``dest``; add ``new`` first)."""
    p.add_argument(old, dest=dest, action=_DeprecatedAlias, new=new, new_default=p.get_default(dest), **kwargs)


class _NoEffect(argparse.Action):
    """A deprecated option that never had an effect on this command: accepted, ignored, warned about once."""

    def __init__(self, option_strings, dest, *, command: str, **kwargs):
        super().__init__(option_strings, argparse.SUPPRESS, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kwargs)
        self.command = command

    def __call__(self, parser, namespace, values, option_string=None):
        old = option_string or self.option_strings[0]
        warn_deprecated(namespace, old, f"{old} is deprecated: it has no effect on {self.command} (drop it)")


def add_no_effect_option(p: argparse.ArgumentParser, option: str, command: str, **kwargs) -> None:
    """Accept ``option`` (hidden from --help) for one more release, ignoring it with a deprecation warning."""
    p.add_argument(option, action=_NoEffect, command=command, **kwargs)


def add_legacy_positional(p: argparse.ArgumentParser, dest: str, old: str, new: str) -> None:
    """Accept one bare argument (e.g. ``export JOB``) as the deprecated spelling of option ``new`` (dest ``dest``).

    It is taken from the leftovers after parsing (:class:`Parser`), so it may stand anywhere
    among the options, as the positional could.
    """
    p.__dict__["_graspgrid_legacy"] = (dest, old, new)


def _take_legacy_positional(parser, ns, extras: list[str], dest: str, old: str, new: str) -> list[str]:
    for i, a in enumerate(extras):
        if a == "--":
            break
        if not a.startswith("-"):
            value = extras.pop(i)
            current = getattr(ns, dest, None)
            if current is not None and current != value:
                parser.error(f"{old} (deprecated) and {new} give different values: use {new} only")
            warn_deprecated(ns, old, f"{old} is deprecated, use {new}")
            setattr(ns, dest, value)
            break
    return extras


def require(p: argparse.ArgumentParser, dest: str, flag: str) -> None:
    """``flag`` (dest ``dest``) is required, under its new or a deprecated spelling; :class:`Parser` checks it."""
    p.__dict__.setdefault("_graspgrid_required", []).append((dest, flag))


def add_job_arg(p: argparse.ArgumentParser, help: str, *, required: bool = True, deprecated: tuple[str, ...] = ()) -> None:
    """``--job ID``: the job a command works on (``deprecated``: old option spellings of it, e.g. ``--reference-job``)."""
    p.add_argument("--job", metavar="ID", default=None, help=help + (" (required)" if required else ""))
    for old in deprecated:
        add_deprecated_alias(p, old, "--job", "job", metavar="ID")
    if required:
        require(p, "job", "--job")


def add_store_arg(p: argparse.ArgumentParser, help: str | None = None, *, deprecated: tuple[str, ...] = ()) -> None:
    """``--store DIR|URI``, the results store (default ./results); ``deprecated``: old spellings (``--out``)."""
    p.add_argument(
        "--store",
        default=DEFAULT_STORE,
        metavar="DIR|URI",
        help=help or f"results store: a directory or a pyarrow.fs URI (default ./{DEFAULT_STORE})",
    )
    for old in deprecated:
        add_deprecated_alias(p, old, "--store", "store", metavar="DIR")


def add_ledger_arg(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--ledger PATH``: the SQLite job ledger (default ``<store>/ledger.sqlite``)."""
    p.add_argument(
        "--ledger",
        default=None,
        metavar="PATH",
        help=help or f"SQLite job ledger (default <store>/{LEDGER_NAME}, the store directory's)",
    )


def local_store_dir(store: str) -> Path | None:
    """The directory of a local results store (a path or a ``file://`` URI); None for a remote one (s3://...)."""
    store = str(store)
    if "://" not in store:
        return Path(store)
    parts = urlsplit(store)
    if parts.scheme == "file":
        return Path(unquote(parts.path))
    return None


def default_ledger(store: str) -> Path | None:
    """The default ledger of results store ``store``: ``<store>/ledger.sqlite``; None for a remote store."""
    d = local_store_dir(store)
    return None if d is None else d / LEDGER_NAME


def ledger_path(args) -> Path:
    """``--ledger``, else the store's default ledger; SpecError for a remote store without ``--ledger``."""
    if getattr(args, "ledger", None):
        return Path(args.ledger)
    path = default_ledger(args.store)
    if path is None:
        from graspgrid.io.object_store import redact_uri

        raise SpecError(f"the results store {redact_uri(args.store)} is not a local directory: name the ledger with --ledger PATH")
    return path


def add_object_args(p: argparse.ArgumentParser, required: bool = True, *, density: bool = True) -> None:
    """--object, --scale and (``density``) --density; without ``density`` the object's density is the default."""
    p.add_argument(
        "--object",
        required=required,
        metavar="REF",
        help="mesh file (OBJ/STL/PLY/GLB/OFF), ycb:<name> (e.g. ycb:025_mug) or builtin:box",
    )
    p.add_argument("--scale", type=float, default=None, help="multiply the mesh by this to get metres (skips the size check)")
    if density:
        p.add_argument("--density", type=float, default=DEFAULT_DENSITY, help="object density [kg/m^3] (default 150)")


def add_grid_args(p: argparse.ArgumentParser, *, step=DEFAULT_STEP, level=DEFAULT_LEVEL, chunk_size=DEFAULT_CHUNK_SIZE) -> None:
    p.add_argument("--step", type=float, default=step, help=f"lattice spacing [m] (default {step})")
    p.add_argument("--level", type=int, default=level, help=f"SO(3) Hopf grid level L, 72*8^L rotations (default {level})")
    p.add_argument("--chunk-size", type=int, default=chunk_size, help=f"grasp ids per chunk (default {chunk_size})")
    add_gripper_arg(p)


def add_gripper_arg(p: argparse.ArgumentParser, default: str | None = DEFAULT_GRIPPER) -> None:
    from graspgrid.grippers import builtin_names

    p.add_argument(
        "--gripper",
        default=default,
        metavar="NAME|FILE",
        help=f"built-in gripper ({', '.join(builtin_names())}) or a gripper file (.yaml)" + (f" (default {default})" if default else ""),
    )


def object_from_args(args) -> GraspObject:
    density = getattr(args, "density", None)
    return resolve_object(args.object, scale=args.scale, density=DEFAULT_DENSITY if density is None else density)


def gripper_from_args(args, store=None) -> tuple[str, GripperResolver]:
    """``--gripper`` as (the reference a spec names, a resolver that finds it).

    A built-in name stays a name. A gripper file (.yaml) is read here and named by its content-hash id
    from then on; with a results ``store`` it is saved there too (``grippers/<id>.json``), so Ray workers
    on any node find it. An uploaded gripper's id is found in ``store``. SpecError otherwise.
    """
    from graspgrid.grippers.files import gripper_from_file

    ref = getattr(args, "gripper", None) or DEFAULT_GRIPPER
    grippers = store.grippers if store is not None else BUILTIN_GRIPPERS
    if is_builtin(ref):
        return ref, grippers
    if ref.endswith((".yaml", ".yml")) or Path(ref).is_file():
        desc = gripper_from_file(ref)
        if store is not None:
            store.put_gripper(desc)
        return desc.content_hash(), grippers.with_grippers(desc)
    if GRIPPER_ID.match(ref) and store is not None:
        grippers.resolve(ref)  # SpecError if the store has no such gripper
        return ref, grippers
    return ref, grippers.with_grippers(grippers.resolve(ref))  # raises: an unknown gripper, named


def spec_from_args(args, store=None) -> tuple[GridSpec, GripperResolver]:
    """The grid spec of --step/--level/--chunk-size/--gripper and the resolver of its gripper (:func:`gripper_from_args`)."""
    ref, grippers = gripper_from_args(args, store)
    spec = GridSpec.for_gripper(ref, grippers, step=args.step, so3_level=args.level, chunk_size=args.chunk_size)
    return spec, grippers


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
