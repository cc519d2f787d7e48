"""Reading ACRONYM grasp files (Eppner, Mousavian, Fox, ICRA 2021; HDF5).

An ACRONYM file holds one object's grasps, simulated in NVIDIA FleX:

* ``grasps/transforms`` (N,4,4): the hand pose in the object frame — the ACRONYM hand
  frame graspgrid uses (origin at the hand base, approach +z, fingers along ±x), metres,
  in the frame of the *scaled* mesh (vertices × ``object/scale``; no recentring).
* ``grasps/qualities/flex/object_in_gripper`` (N,) 0/1 and
  ``grasps/qualities/flex/object_motion_during_{closing,shaking}_{linear,angular}`` (N,):
  FleX's labels and motion records (m, rad).
* ``object/file`` (mesh path relative to the data set root), ``object/scale``,
  ``object/density`` [kg/m^3], ``object/friction``, ``object/mass`` [kg], ``object/com`` (3,) [m].

:func:`read_acronym` returns all of it as an :class:`AcronymGrasps`;
:func:`acronym_mesh_path` finds the mesh next to the file when the data set tree is not
there (the file's ``object/file`` relative to the h5's directory, its ancestors, or just
its base name beside the h5).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graspgrid.errors import SpecError

FLEX_FIELDS = (
    "object_in_gripper",
    "object_motion_during_closing_linear",
    "object_motion_during_closing_angular",
    "object_motion_during_shaking_linear",
    "object_motion_during_shaking_angular",
)


@dataclass
class AcronymGrasps:
    """One ACRONYM file's grasps and object record.

    transforms : (N,4,4) float64 hand poses in the scaled mesh's frame [m].
    flex : FleX quality arrays by field name (``object_in_gripper`` as bool), (N,) each;
        the fields the file lacks are absent.
    mesh_file : ``object/file`` as stored (relative to the data set root), or None.
    scale, density [kg/m^3], friction, mass [kg] : the object record (None when absent).
    com : (3,) centre of mass [m] in the scaled mesh's frame, or None.
    """

    path: Path
    transforms: np.ndarray
    flex: dict[str, np.ndarray] = field(default_factory=dict)
    mesh_file: str | None = None
    scale: float | None = None
    density: float | None = None
    friction: float | None = None
    mass: float | None = None
    com: np.ndarray | None = None
    simulation_spec: dict | None = None  # the SimulationSpec dict of a graspgrid export (root attribute), else None

    def __len__(self) -> int:
        return len(self.transforms)

    @property
    def success(self) -> np.ndarray | None:
        """(N,) bool FleX success labels, or None."""
        return self.flex.get("object_in_gripper")


def is_acronym_file(path: str | os.PathLike) -> bool:
    return Path(path).suffix.lower() in (".h5", ".hdf5")


def _scalar(f, key: str):
    if key not in f:
        return None
    v = f[key][()]
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return v
    return v.item() if hasattr(v, "item") else v


def read_acronym(path: str | os.PathLike) -> AcronymGrasps:
    """Read an ACRONYM grasp file; SpecError if it is not one (see the module docstring)."""
    import h5py

    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise SpecError(f"{path}: not a readable HDF5 file ({e})") from None
    with f:
        if "grasps/transforms" not in f:
            raise SpecError(f"{path}: no grasps/transforms dataset (not an ACRONYM grasp file)")
        T = np.asarray(f["grasps/transforms"][()], np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise SpecError(f"{path}: grasps/transforms must be (N,4,4), got {T.shape}")
        flex = {}
        for name in FLEX_FIELDS:
            key = f"grasps/qualities/flex/{name}"
            if key in f:
                a = np.asarray(f[key][()]).reshape(-1)
                if len(a) != len(T):
                    raise SpecError(f"{path}: {key} has {len(a)} rows for {len(T)} grasps")
                flex[name] = a.astype(bool) if name == "object_in_gripper" else a.astype(np.float64)
        mesh_file = _scalar(f, "object/file")
        com = _scalar(f, "object/com")
        spec_attr = f.attrs.get("simulation_spec")
        try:
            sim_spec = json.loads(spec_attr) if spec_attr is not None else None
        except (TypeError, ValueError):
            raise SpecError(f"{path}: root attribute simulation_spec is not JSON") from None

        def num(key):
            v = _scalar(f, key)
            return None if v is None else float(np.asarray(v).reshape(-1)[0])

        rec = AcronymGrasps(
            path=path,
            transforms=T,
            flex=flex,
            mesh_file=str(mesh_file) if mesh_file is not None else None,
            scale=num("object/scale"),
            density=num("object/density"),
            friction=num("object/friction"),
            mass=num("object/mass"),
            com=None if com is None else np.asarray(com, np.float64).reshape(3),
            simulation_spec=sim_spec if isinstance(sim_spec, dict) else None,
        )
    _check_rotations(rec.transforms, path)
    return rec


def _check_rotations(T: np.ndarray, path: Path) -> None:
    if not np.all(np.isfinite(T)):
        raise SpecError(f"{path}: grasps/transforms contains NaN/inf")
    if len(T):
        R = T[:, :3, :3]
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
        if err > 1e-5:
            raise SpecError(f"{path}: grasps/transforms rotation parts are not rotations (max |RᵀR - I| = {err:.2g})")


def acronym_mesh_path(rec: AcronymGrasps) -> Path:
    """The mesh file of ``rec``: ``object/file`` under the h5's directory or an ancestor, else its base name beside the h5."""
    if not rec.mesh_file:
        raise SpecError(f"{rec.path}: no object/file; name the mesh with --object")
    rel = Path(rec.mesh_file)
    here = rec.path.resolve().parent
    for base in (here, *here.parents):
        if (base / rel).is_file():
            return base / rel
    if (here / rel.name).is_file():
        return here / rel.name
    raise SpecError(f"{rec.path}: its mesh {rec.mesh_file!r} is not beside it; name the mesh with --object")
