"""Grippers as data: gripper files (YAML, :mod:`.schema`), the built-ins shipped here, and lookup by name.

A gripper is named in specs by a string that :func:`resolve_gripper` turns into a
:class:`~graspgrid.gripper.GripperDescription`:

* a built-in name (:data:`BUILTIN_FILES`, plus ``franka_panda_boxes`` defined in code);
* the path of a gripper file (``.yaml`` / ``.yml``), mesh paths relative to it;
* the content-hash id of a gripper registered in this process (:func:`register_gripper`,
  e.g. one read from a results store).

Descriptions are frozen, so loaded ones are cached and shared.
"""

from __future__ import annotations

import threading
from functools import lru_cache
from pathlib import Path

import yaml

from ..errors import SpecError
from ..gripper import GripperDescription
from .schema import FORMAT, GripperFile, build_description, parse_gripper_file

DATA_DIR = Path(__file__).resolve().parent
BUILTIN_FILES = {
    "franka_panda": "franka_panda.yaml",
    "robotiq_2f85": "robotiq_2f85.yaml",
    "umi_gripper": "umi_gripper.yaml",
}
MAX_FILE_BYTES = 4_000_000

_registry: dict[str, GripperDescription] = {}
_registry_lock = threading.Lock()

__all__ = [
    "BUILTIN_FILES",
    "FORMAT",
    "GripperFile",
    "builtin_names",
    "gripper_from_text",
    "load_gripper",
    "register_gripper",
    "resolve_gripper",
]


def builtin_names() -> list[str]:
    from ..gripper import GRIPPERS

    return sorted(GRIPPERS)


def _parse_yaml(text: str | bytes, where: str) -> object:
    if len(text) > MAX_FILE_BYTES:
        raise SpecError(f"gripper file {where}: larger than {MAX_FILE_BYTES} bytes")
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SpecError(f"gripper file {where}: not valid YAML ({e.__class__.__name__})") from None


def gripper_from_text(text: str | bytes, *, base_dir: Path | None = None, meshes: dict[str, bytes] | None = None) -> GripperDescription:
    """The description in a gripper file's text; meshes by file name from ``meshes`` or ``base_dir``."""
    return build_description(parse_gripper_file(_parse_yaml(text, "(text)")), base_dir, meshes)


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


def resolve_gripper(ref: str) -> GripperDescription:
    """Built-in name, registered content-hash id, or gripper file path -> description."""
    from ..gripper import GRIPPERS

    if not isinstance(ref, str) or not ref:
        raise SpecError(f"gripper must be a non-empty name or path, got {ref!r}")
    if ref in GRIPPERS:
        return GRIPPERS[ref]()
    with _registry_lock:
        hit = _registry.get(ref)
    if hit is not None:
        return hit
    if ref.endswith((".yaml", ".yml")):
        p = Path(ref).expanduser()
        if not p.is_file():
            raise SpecError(f"gripper file {ref!r} does not exist")
        st = p.resolve().stat()
        return _load_file(str(p.resolve()), st.st_mtime_ns, st.st_size)
    raise SpecError(f"unknown gripper {ref!r}; known: {builtin_names()} or a gripper file (.yaml)")
