"""Where objects come from: files, the built-in default, and the YCB object set.

Object references accepted by the CLI and the job specs:

* a path to a mesh file (OBJ/STL/PLY/GLB/OFF);
* ``builtin:box`` — a 5 x 5 x 10 cm box centred at the origin, the default object of
  ``graspgrid run`` (needs no files);
* ``ycb:<name>`` (e.g. ``ycb:025_mug``) — a YCB object from the local YCB directory:
  ``$GRASPGRID_YCB_DIR`` if set, else ``../shared/data/ycb`` beside the project, else
  ``~/.cache/graspgrid/ycb``. ``graspgrid fetch-ycb`` downloads the official YCB
  16k-face "google" meshes there (:mod:`graspgrid.objects.ycb`).
"""

from __future__ import annotations

import os
from pathlib import Path

import trimesh

from graspgrid.errors import UnreadableMeshError
from graspgrid.objects.mesh import DEFAULT_DENSITY, GraspObject, load_object

# graspgrid/objects/catalog.py -> the project root is three levels up (the module moved into objects/).
PROJECT_ROOT = Path(__file__).resolve().parents[2]
SHARED_YCB = PROJECT_ROOT.parent / "shared" / "data" / "ycb"
CACHE_YCB = Path.home() / ".cache" / "graspgrid" / "ycb"

# The 21 YCB-Video objects of the paper.
YCB_VIDEO_OBJECTS = (
    "002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can", "006_mustard_bottle",
    "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box", "010_potted_meat_can", "011_banana",
    "019_pitcher_base", "021_bleach_cleanser", "024_bowl", "025_mug", "035_power_drill", "036_wood_block",
    "037_scissors", "040_large_marker", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick",
)  # fmt: skip

BUILTIN_BOX_SIZE = (0.05, 0.05, 0.10)  # m


def ycb_dirs() -> list[Path]:
    """Directories searched for ``ycb:<name>``, in order."""
    dirs = []
    if os.environ.get("GRASPGRID_YCB_DIR"):
        dirs.append(Path(os.environ["GRASPGRID_YCB_DIR"]))
    dirs += [SHARED_YCB, CACHE_YCB]
    return dirs


def ycb_mesh_path(name: str) -> Path:
    """Path of the mesh of YCB object ``name`` (``<dir>/<name>/textured.obj`` or the google_16k layout)."""
    for d in ycb_dirs():
        for rel in (f"{name}/textured.obj", f"{name}/google_16k/textured.obj"):
            p = d / rel
            if p.is_file():
                return p
    searched = ", ".join(str(d) for d in ycb_dirs())
    raise UnreadableMeshError(
        f"YCB object {name!r} not found (searched {searched}); run `graspgrid fetch-ycb {name}` or set GRASPGRID_YCB_DIR"
    )


def builtin_box() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=BUILTIN_BOX_SIZE)


def resolve_object(ref: str, *, scale: float | None = None, density: float = DEFAULT_DENSITY) -> GraspObject:
    """Load the object named by ``ref`` (see the module docstring)."""
    if ref.startswith("builtin:"):
        kind = ref.split(":", 1)[1]
        if kind != "box":
            raise UnreadableMeshError(f"unknown built-in object {kind!r}; available: box")
        data = trimesh.exchange.ply.export_ply(builtin_box(), encoding="binary")
        return load_object(data, file_type="ply", scale=scale, density=density, name="builtin_box")
    if ref.startswith("ycb:"):
        name = ref.split(":", 1)[1]
        return load_object(ycb_mesh_path(name), scale=scale, density=density, name=name)
    return load_object(ref, scale=scale, density=density)
