"""The grasp files ``graspgrid coverage`` reads: its own outputs, whatever the command that wrote them.

* chunk files and directories of them (``graspgrid filter`` / ``run`` output):
  :func:`graspgrid.scoring.reference.load_reference`;
* pose files, ``.npy`` (N,4,4) and Parquet pose tables (``graspgrid sample`` / ``simulate``,
  ``selection.parquet``): :func:`graspgrid.io.poses_io.load_pose_set`;
* every format ``graspgrid export`` writes (:data:`graspgrid.io.export.FORMATS`): ACRONYM ``.h5``
  (read with :func:`graspgrid.io.acronym.read_acronym`, also any ACRONYM data-set file),
  GraspGen ``.json`` and ``.npz``: :func:`read_export`.

An export carries its job's grid spec (``grid_spec``), so it can serve as a *reference*
(:func:`export_reference`): its successful grasps (label 1) when the job was simulated, else
all of its (feasible) poses, with each pose's orientation index found on the grid's SO(3)
set. A subsampled export (``--max``) is a subsampled reference.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.io.export import FORMATS

EXPORT_SUFFIXES = {".h5": "acronym", ".hdf5": "acronym", FORMATS["graspgen"]: "graspgen", FORMATS["npz"]: "npz"}


@dataclass(frozen=True)
class ExportedGrasps:
    """The grasps of one export file.

    transforms : (N,4,4) float64 hand poses in the object frame [m].
    labels : (N,) int8, 1 held, 0 dropped, -1 not simulated; None when the file has none.
    meta : the graspgrid record (``grid_spec``, ``object_id``, ``simulation_spec_hash``, ``job_id``, ...);
        {} for a file graspgrid did not write (an ACRONYM data-set file).
    """

    path: Path
    format: str
    transforms: np.ndarray
    labels: np.ndarray | None
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.transforms)

    def poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N,3) [m], quats (N,4) w,x,y,z)."""
        from graspgrid.geometry.transforms import matrices_to_poses

        if not len(self.transforms):
            return np.zeros((0, 3)), np.zeros((0, 4))
        try:
            return matrices_to_poses(self.transforms)
        except ValueError as e:
            raise SpecError(f"{self.path}: {e}") from None

    def success(self) -> np.ndarray | None:
        """(N,) bool simulation labels where every grasp has one (as :func:`~graspgrid.io.poses_io.load_pose_set`), else None."""
        if self.labels is None or not len(self.labels) or (self.labels < 0).any():
            return None
        return self.labels == 1


def is_export_file(path: str | Path) -> bool:
    return Path(path).suffix.lower() in EXPORT_SUFFIXES


def read_export(path: str | Path) -> ExportedGrasps:
    """Read an export file of any :data:`graspgrid.io.export.FORMATS` format (by its suffix); SpecError if unreadable."""
    path = Path(path)
    fmt = EXPORT_SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise SpecError(f"{path}: not an export file ({', '.join(sorted(EXPORT_SUFFIXES))})")
    if not path.is_file():
        raise SpecError(f"{path}: no such file")
    return {"acronym": _read_acronym, "graspgen": _read_graspgen, "npz": _read_npz}[fmt](path)


def _json_attr(v):
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, str) and (v[:1] in "{[" or v == "null"):  # the writer stores dicts and None as JSON
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v


def _read_acronym(path: Path) -> ExportedGrasps:
    import h5py

    from graspgrid.io.acronym import read_acronym

    rec = read_acronym(path)  # transforms (checked), FleX labels of a data-set file
    labels = None if rec.success is None else rec.success.astype(np.int8)
    with h5py.File(path, "r") as f:
        meta = {k: _json_attr(v) for k, v in f.attrs.items()}
        key = f"grasps/qualities/{meta.get('quality_source', '')}/object_in_gripper"
        if meta.get("quality_source") and key in f:  # graspgrid's labels, -1 for unsimulated (the flex alias reads those as held)
            labels = np.asarray(f[key][()]).reshape(-1).astype(np.int8)
    if labels is not None and len(labels) != len(rec.transforms):
        raise SpecError(f"{path}: {len(labels)} labels for {len(rec.transforms)} grasps")
    return ExportedGrasps(path, "acronym", rec.transforms, labels, meta)


def _read_graspgen(path: Path) -> ExportedGrasps:
    from graspgrid.io.grasp_formats import graspgen_json  # the one decoder of GraspGen's JSON (uploads use it too)

    try:
        g = graspgen_json(path.read_bytes())
    except OSError as e:
        raise SpecError(f"{path}: not a GraspGen grasp file ({type(e).__name__}: {e})") from None
    except SpecError as e:
        raise SpecError(f"{path}: not a GraspGen grasp file ({e})") from None
    T, held = g["transforms"], g.get("object_in_gripper")
    labels = None if held is None else np.asarray(held, bool).astype(np.int8)
    status = g.get("sim_status")
    if labels is not None and status is not None and len(status) == len(labels):
        labels[np.asarray(status, object) == ""] = -1  # not simulated
    return ExportedGrasps(path, "graspgen", T, labels, g["record"])


def _read_npz(path: Path) -> ExportedGrasps:
    try:
        with np.load(path, allow_pickle=False) as z:
            T = np.asarray(z["transforms"], np.float64)
            labels = np.asarray(z["labels"], np.int8) if "labels" in z.files else None
            meta = json.loads(str(z["meta"][()])) if "meta" in z.files else {}
    except (OSError, ValueError, KeyError) as e:
        raise SpecError(f"{path}: not a graspgrid npz export ({type(e).__name__}: {e})") from None
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise SpecError(f"{path}: transforms must be (N,4,4), got {T.shape}")
    return ExportedGrasps(path, "npz", T, labels, meta)


def export_reference(ex: ExportedGrasps):
    """The :class:`~graspgrid.scoring.reference.ReferenceSet` of an export: see the module docstring."""
    from scipy.spatial import cKDTree

    from graspgrid.geometry.grid import GridSpec
    from graspgrid.scoring.reference import ReferenceSet

    grid_d = ex.meta.get("grid_spec")
    if not isinstance(grid_d, dict):
        raise SpecError(f"{ex.path}: no grid_spec (not a graspgrid export of a grid job), so it cannot be a reference; use it as --samples")
    spec = GridSpec.from_dict(grid_d)
    simulated = ex.meta.get("simulation_spec_hash") is not None or (ex.labels is not None and bool((ex.labels >= 0).any()))
    if simulated and ex.labels is None:
        raise SpecError(f"{ex.path}: a simulated job's export without labels")
    keep = (ex.labels == 1) if simulated and ex.labels is not None else np.ones(len(ex), bool)
    P, Q = ex.poses()
    P, Q = P[keep], Q[keep]
    O = np.asarray(spec.orientations(), np.float64)
    ori = np.zeros(len(Q), np.int64)
    if len(Q):
        dist, idx = cKDTree(np.concatenate([O, -O])).query(Q)
        if dist.max() > 1e-6:
            raise SpecError(f"{ex.path}: poses off the grid's SO(3) orientations (by {dist.max():.3g}): not this grid's export")
        ori = (idx % len(O)).astype(np.int64)
    ijk = np.rint(P / spec.step).astype(np.int64)
    return ReferenceSet(
        str(ex.meta.get("object_id") or ""),
        spec,
        P,
        Q,
        ori,
        ijk,
        "simulated" if simulated else "feasible",
        len(ex),
        1,  # one file
    )
