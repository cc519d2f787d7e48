"""Reading and writing sets of hand poses: ``.npy`` (N,4,4), ``.parquet`` (the chunk schema), ACRONYM ``.h5`` (read only).

Poses are the ACRONYM hand frame in the object frame, metres, quaternions (w, x, y, z).

* ``.npy``: a numeric (N,4,4) array of homogeneous hand poses.
* ``.parquet``: any table with the chunk schema's pose columns ``position_x/y/z`` and
  ``quat_w/x/y/z`` (a chunk file of :mod:`graspgrid.io.chunkio`, a sample file written by
  :func:`write_samples`, or a ``graspgrid simulate --poses`` result). Sample files use
  the full :data:`~graspgrid.io.chunkio.CHUNK_SCHEMA` with ``grasp_id = -1`` and
  ``orientation_index = -1`` (a sample is not a grid grasp, and reusing the grid-id
  column for a sample index would let the two be confused; the sample index is the row
  number) and ``outcome = "feasible"``; sampler, parameters, seed and counts go into the
  file metadata under ``graspgrid.sampler``.
* ``.h5`` / ``.hdf5``: an ACRONYM grasp file's ``grasps/transforms`` (see :mod:`graspgrid.io.acronym`).

:func:`load_poses` is the one loader behind ``graspgrid simulate --poses``,
``graspgrid coverage --samples`` and the evaluation code.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from graspgrid.errors import ChunkFileError, SpecError
from graspgrid.io.atomicfile import write_atomic, write_parquet_atomic

POS_COLS = ("position_x", "position_y", "position_z")
QUAT_COLS = ("quat_w", "quat_x", "quat_y", "quat_z")


def _check_matrices(T: np.ndarray, where: str) -> np.ndarray:
    if T.ndim != 3 or T.shape[1:] != (4, 4) or not np.issubdtype(T.dtype, np.number):
        raise SpecError(f"{where}: poses must be a numeric (N,4,4) array, got {T.dtype} {T.shape}")
    T = T.astype(np.float64)
    if not np.all(np.isfinite(T)):
        raise SpecError(f"{where}: poses contain NaN/inf")
    R = T[:, :3, :3]
    if len(T):
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
        if err > 1e-6 or np.abs(np.linalg.det(R) - 1).max() > 1e-6:
            raise SpecError(f"{where}: the rotation parts are not rotations (max |RᵀR - I| = {err:.2g})")
    return T


def read_pose_table(path: str | os.PathLike) -> pa.Table:
    """The Parquet table at ``path`` (must hold the pose columns)."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid) as e:
        raise ChunkFileError(f"{path}: not a readable Parquet file ({e})") from None
    missing = [c for c in POS_COLS + QUAT_COLS if c not in table.column_names]
    if missing:
        raise ChunkFileError(f"{path}: lacks the pose column(s) {missing}")
    return table


def table_poses(table: pa.Table) -> tuple[np.ndarray, np.ndarray]:
    """(positions (N,3) [m], quats (N,4) w,x,y,z normalised) of a pose table."""
    p = np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in POS_COLS], axis=1).astype(np.float64)
    q = np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in QUAT_COLS], axis=1).astype(np.float64)
    n = np.linalg.norm(q, axis=1, keepdims=True)
    if len(q) and (not np.all(np.isfinite(p)) or not np.all(np.isfinite(n)) or n.min() < 1e-9):
        raise SpecError("pose table holds NaN/inf positions or zero quaternions")
    return p, q / np.where(n > 0, n, 1.0)


def load_poses(path: str | os.PathLike) -> np.ndarray:
    """(N,4,4) float64 hand poses from a ``.npy`` or ``.parquet`` file (see the module docstring)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            T = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise SpecError(f"{path}: not a readable .npy array ({e})") from None
        return _check_matrices(T, str(path))
    if suffix in (".parquet", ".pq"):
        from graspgrid.geometry.transforms import poses_to_matrices

        p, q = table_poses(read_pose_table(path))
        return poses_to_matrices(p, q) if len(p) else np.zeros((0, 4, 4))
    if suffix in (".h5", ".hdf5"):
        from graspgrid.io.acronym import read_acronym

        return _check_matrices(read_acronym(path).transforms, str(path))
    raise SpecError(f"{path}: poses must be a .npy (N,4,4) array, a .parquet pose table or an ACRONYM .h5 file")


def load_pose_set(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(positions (N,3), quats (N,4), success (N,) bool or None) from .npy / .parquet.

    ``success`` is the ``object_in_gripper`` column where every row has it (simulated poses).
    """
    path = Path(path)
    if path.suffix.lower() == ".npy":
        from graspgrid.geometry.transforms import matrices_to_poses

        T = load_poses(path)
        return (*matrices_to_poses(T), None) if len(T) else (np.zeros((0, 3)), np.zeros((0, 4)), None)
    table = read_pose_table(path)
    p, q = table_poses(table)
    success = None
    if "object_in_gripper" in table.column_names and table.column("object_in_gripper").null_count == 0 and len(p):
        success = table.column("object_in_gripper").to_numpy(zero_copy_only=False).astype(bool)
    return p, q, success


def sample_table(
    positions: np.ndarray, quats: np.ndarray, meta: dict | None = None, sim_columns: dict[str, list] | None = None
) -> pa.Table:
    """Feasible samples as a table in the chunk schema (see the module docstring).

    ``sim_columns``: the simulation columns (``SimulationResult.columns()``), one value per
    sample, or None (left null). ``meta`` goes into the file metadata as ``graspgrid.sampler``.
    """
    from graspgrid.io.chunkio import CHUNK_SCHEMA, with_sim_columns

    p = np.asarray(positions, np.float64).reshape(-1, 3)
    q = np.asarray(quats, np.float64).reshape(-1, 4)
    n = len(p)
    cols = {
        "grasp_id": np.full(n, -1, np.int64),
        "orientation_index": np.full(n, -1, np.int32),
        **{c: p[:, i] for i, c in enumerate(POS_COLS)},
        **{c: q[:, i] for i, c in enumerate(QUAT_COLS)},
        "outcome": ["feasible"] * n,
    }
    arrays = [pa.array(cols[f.name], f.type) if f.name in cols else pa.nulls(n, f.type) for f in CHUNK_SCHEMA]
    table = pa.Table.from_arrays(arrays, schema=CHUNK_SCHEMA)
    if sim_columns is not None:
        table = with_sim_columns(table, sim_columns)
    kv = {
        b"graspgrid.sampler": json.dumps(meta or {}, sort_keys=True).encode(),
        b"graspgrid.units": b'"m, rad; quaternions w,x,y,z; hand pose (ACRONYM frame) in the object frame"',
    }
    return table.replace_schema_metadata(kv)


def write_samples(path: str | os.PathLike, positions: np.ndarray, quats: np.ndarray, meta: dict | None = None) -> Path:
    """Write feasible samples to ``.npy`` ((N,4,4)) or ``.parquet`` (chunk schema), atomically."""
    from graspgrid.geometry.transforms import poses_to_matrices

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".npy", ".parquet"):
        raise SpecError(f"{path}: --out must end in .npy or .parquet")
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    q = np.asarray(quats, np.float64).reshape(-1, 4)
    if suffix == ".npy":
        return write_atomic(path, lambda fh: np.save(fh, poses_to_matrices(p, q)))
    write_parquet_atomic(sample_table(p, q, meta), path)
    return path
