"""Reading gripper files (YAML, :mod:`graspgrid.grippers.schema`): from text, from an upload, from a path.

The YAML is scanned as a stream of parser events before any Python object is built (depth, size,
no anchors or aliases), because a gripper file can be an upload. Descriptions are frozen, so a
file loaded once is cached by (path, mtime, size).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import yaml

from graspgrid.errors import SpecError
from graspgrid.grippers.description import GripperDescription
from graspgrid.grippers.schema import build_description, parse_gripper_file

MAX_FILE_BYTES = 4_000_000
# YAML nesting (mappings and sequences) a gripper file may use: the format needs 5 (the file, parts,
# parts[i], parts[i].box, parts[i].box.lo); deeper input is refused before PyYAML's recursive composer sees it.
MAX_YAML_DEPTH = 32
# YAML events (values, keys, collections) a gripper file may hold: the built-ins have 800-14,000; 100,000 is
# ~30,000 inline vertices. Building Python objects costs ~10-45 µs per event, so an unbounded flat file of a few
# MB (a million numbers) held a worker thread for a minute; larger meshes belong in mesh files.
MAX_YAML_EVENTS = 100_000
# The scanner's parser: libyaml's when available (fast), else PyYAML's own.
_SCAN_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _parse_yaml(text: str | bytes, where: str) -> object:
    if len(text) > MAX_FILE_BYTES:
        raise SpecError(f"gripper file {where}: larger than {MAX_FILE_BYTES} bytes")
    loader = _SCAN_LOADER  # libyaml's SafeLoader when available: the same objects, ~5x faster
    try:
        try:
            _check_yaml_events(text, where, loader)
        except yaml.YAMLError:
            if loader is yaml.SafeLoader:
                raise
            loader = yaml.SafeLoader  # libyaml is stricter in places: let PyYAML's own parser decide
            _check_yaml_events(text, where, loader)
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as e:
        raise SpecError(f"gripper file {where}: not valid YAML ({e.__class__.__name__})") from None
    except RecursionError:  # defensive: the depth scan should have refused this
        raise SpecError(f"gripper file {where}: YAML nested too deeply") from None
    except (ValueError, OverflowError) as e:  # e.g. an integer of more than 4300 digits
        raise SpecError(f"gripper file {where}: a YAML value cannot be read ({e.__class__.__name__}: {str(e)[:80]})") from None


def _check_yaml_events(text: str | bytes, where: str, loader: type) -> None:
    """Refuse, from the parser's event stream (before any Python object is built), nesting deeper than
    :data:`MAX_YAML_DEPTH` and any anchor or alias: no gripper file needs them, and aliases expand
    (the "billion laughs" file is a few hundred bytes)."""
    depth = 0
    for n, event in enumerate(yaml.parse(text, Loader=loader)):
        if n >= MAX_YAML_EVENTS:
            raise SpecError(
                f"gripper file {where}: more than {MAX_YAML_EVENTS:,} YAML values: give large meshes as mesh files "
                "(a part's `mesh:`), not as inline vertices"
            )
        if isinstance(event, yaml.AliasEvent):
            raise SpecError(f"gripper file {where}: YAML aliases (*{event.anchor}) are not allowed")
        if getattr(event, "anchor", None) is not None:
            raise SpecError(f"gripper file {where}: YAML anchors (&{event.anchor}) are not allowed")
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise SpecError(f"gripper file {where}: YAML nesting deeper than {MAX_YAML_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def gripper_from_text(text: str | bytes, *, base_dir: Path | None = None, meshes: dict[str, bytes] | None = None) -> GripperDescription:
    """The description in a gripper file's text; meshes by file name from ``meshes`` or ``base_dir``."""
    return build_description(parse_gripper_file(_parse_yaml(text, "(text)")), base_dir, meshes)


def gripper_from_upload(text: bytes, meshes: dict[str, bytes]) -> GripperDescription:
    """The description of an uploaded gripper file and its mesh files (no filesystem access).

    ``meshes`` maps each file's name to its bytes; a name matches a part's ``mesh:`` path, or that
    path's last component when only one part's path ends so; a linkage hand's MJCF
    (``simulation.mjcf``) is one of those files too, and its text is kept in the description. SpecError
    naming the field for a bad file or a file that nothing names. Whether a linkage MJCF loads in MuJoCo
    is the simulation's to say: uploads go through
    :func:`graspgrid.simulation.linkage.load_uploaded_gripper`, which calls this first.
    """
    f = parse_gripper_file(_parse_yaml(text, "(upload)"))
    referenced = sorted({p.mesh for p in f.parts if p.mesh} | ({f.simulation.mjcf} if f.simulation.mjcf else set()))
    by_path: dict[str, bytes] = {}
    for name, data in meshes.items():
        if name in referenced:
            by_path[name] = data
            continue
        same_base = [r for r in referenced if Path(r).name == Path(name).name]
        if len(same_base) != 1:
            raise SpecError(f"meshes: {name!r} is not a mesh that a part names (the file's mesh paths: {referenced})")
        by_path[same_base[0]] = data
    return build_description(f, None, by_path)


@lru_cache(maxsize=64)
def _load_file(path: str, mtime_ns: int, size: int) -> GripperDescription:
    p = Path(path)
    return build_description(parse_gripper_file(_parse_yaml(p.read_bytes(), path)), p.parent)


def gripper_from_file(path: str | Path) -> GripperDescription:
    """The description in the gripper file at ``path`` (mesh paths relative to it); SpecError if none."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise SpecError(f"gripper file {str(path)!r} does not exist")
    st = p.resolve().stat()
    return _load_file(str(p.resolve()), st.st_mtime_ns, st.st_size)
