"""Grippers as data: gripper files (YAML, :mod:`.schema`), the built-ins shipped here, and lookup by name.

A gripper is named in specs by a string that :func:`resolve_gripper` turns into a
:class:`~graspgrid.grippers.description.GripperDescription`:

* a built-in name (:data:`BUILTIN_FILES`, plus ``franka_panda_boxes`` defined in code);
* the path of a gripper file (``.yaml`` / ``.yml``), mesh paths relative to it;
* the content-hash id of a gripper registered in this process (:func:`register_gripper`),
  or of one uploaded to a results store that this process has open (:func:`add_gripper_store`:
  every :class:`graspgrid.io.object_store.ObjectStore` adds itself, so workers find uploaded grippers by id).

Descriptions are frozen, so loaded ones are cached and shared.
"""

from __future__ import annotations

import re
import threading
import weakref
from functools import lru_cache
from pathlib import Path

import yaml

from graspgrid.errors import SpecError
from graspgrid.grippers.description import GripperDescription
from graspgrid.grippers.schema import FORMAT, GripperFile, build_description, parse_gripper_file

DATA_DIR = Path(__file__).resolve().parent
BUILTIN_FILES = {
    "franka_panda": "franka_panda.yaml",
    "robotiq_2f85": "robotiq_2f85.yaml",
    "umi_gripper": "umi_gripper.yaml",
}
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

_registry: dict[str, GripperDescription] = {}
_registry_lock = threading.Lock()
GRIPPER_ID = re.compile(r"^[0-9a-f]{16}$")  # a content hash: the id of an uploaded gripper
# Stores this process has open (weakly: a store dropped by its owner stops being asked).
_stores: weakref.WeakSet = weakref.WeakSet()

__all__ = [
    "BUILTIN_FILES",
    "FORMAT",
    "GRIPPER_ID",
    "GripperFile",
    "add_gripper_store",
    "builtin_names",
    "gripper_from_text",
    "gripper_from_upload",
    "load_gripper",
    "register_gripper",
    "resolve_gripper",
]


def builtin_names() -> list[str]:
    from graspgrid.grippers.description import GRIPPERS

    return sorted(GRIPPERS)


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
    naming the field for a bad file, a file that nothing names, or an MJCF that does not load.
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
    desc = build_description(f, None, by_path)
    if desc.simulation_mjcf:
        from graspgrid.simulation.linkage import linkage_hand
        from graspgrid.simulation.spec import SimulationSpec

        linkage_hand(desc, SimulationSpec())  # fail at upload, not in a worker: the MJCF must load and fit the parts
    return desc


@lru_cache(maxsize=64)
def _load_file(path: str, mtime_ns: int, size: int) -> GripperDescription:
    p = Path(path)
    return build_description(parse_gripper_file(_parse_yaml(p.read_bytes(), path)), p.parent)


def load_gripper(path_or_name: str | Path) -> GripperDescription:
    """A gripper from a file path, a built-in name or a registered id (SpecError if none)."""
    return resolve_gripper(str(path_or_name))


def load_builtin_file(name: str) -> GripperDescription:
    """The built-in gripper ``name`` from its file shipped in this package."""
    p = DATA_DIR / BUILTIN_FILES[name]
    st = p.stat()
    return _load_file(str(p), st.st_mtime_ns, st.st_size)


def register_gripper(desc: GripperDescription) -> str:
    """Make ``desc`` resolvable by its content hash in this process; returns that id."""
    gid = desc.content_hash()
    with _registry_lock:
        _registry[gid] = desc
    return gid


def add_gripper_store(store) -> None:
    """Let :func:`resolve_gripper` look uploaded grippers up by id in ``store`` (an ObjectStore)."""
    with _registry_lock:
        _stores.add(store)


def _from_stores(gid: str) -> GripperDescription | None:
    """The gripper ``gid`` from the first open store that holds it (registered for next time), or None."""
    with _registry_lock:
        stores = list(_stores)
    for store in stores:
        desc = store.load_gripper(gid)
        if desc is not None:
            register_gripper(desc)
            return desc
    return None


def resolve_gripper(ref: str) -> GripperDescription:
    """Built-in name, registered or stored content-hash id, or gripper file path -> description."""
    from graspgrid.grippers.description import GRIPPERS

    if not isinstance(ref, str) or not ref:
        raise SpecError(f"gripper must be a non-empty name or path, got {ref!r}")
    if ref in GRIPPERS:
        return GRIPPERS[ref]()
    with _registry_lock:
        hit = _registry.get(ref)
    if hit is not None:
        return hit
    if GRIPPER_ID.match(ref):
        stored = _from_stores(ref)
        if stored is not None:
            return stored
    if ref.endswith((".yaml", ".yml")):
        p = Path(ref).expanduser()
        if not p.is_file():
            raise SpecError(f"gripper file {ref!r} does not exist")
        st = p.resolve().stat()
        return _load_file(str(p.resolve()), st.st_mtime_ns, st.st_size)
    raise SpecError(
        f"unknown gripper {ref!r}; known: {builtin_names()}, an uploaded gripper's id (GET /v1/grippers) or a gripper file (.yaml)"
    )
