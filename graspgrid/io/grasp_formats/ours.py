"""graspgrid's own layouts, all in the reference gripper's ACRONYM frame: ``npz`` (``export --format npz``:
``transforms`` (N,4,4), optional ``scores`` (N,)), ``parquet`` (the pose tables of :mod:`graspgrid.io.poses_io`:
``position_x/y/z`` [m], unit ``quat_w/x/y/z``, optional ``score``) and ``npy`` (a plain (N,4,4) array, no scores)."""

from __future__ import annotations

import io

import numpy as np

from graspgrid.errors import GraspSetError
from graspgrid.io.grasp_formats.containers import npy_bytes, npz_bytes, npz_member, open_zip, read_npy
from graspgrid.io.grasp_formats.validate import check_count, checked, checked_scores, from_quats


def read_npz(data: bytes, max_grasps: int) -> tuple[np.ndarray, np.ndarray | None]:
    z = open_zip(data)
    with z:
        T = checked(np.asarray(npz_member(z, "transforms.npy", max_grasps), np.float64), "transforms")
        s = npz_member(z, "scores.npy", max_grasps) if "scores.npy" in z.namelist() else None
    return T, checked_scores(s, len(T), "scores")


def write_npz(T: np.ndarray, s: np.ndarray | None) -> bytes:
    return npz_bytes({"transforms": T, **({"scores": s} if s is not None else {})})


def read_npy_poses(data: bytes, max_grasps: int) -> tuple[np.ndarray, None]:
    T = read_npy(io.BytesIO(data), "poses", max_grasps)
    return checked(np.asarray(T, np.float64), "poses"), None


def write_npy(T: np.ndarray) -> bytes:
    return npy_bytes(T)


def read_parquet(data: bytes, max_grasps: int) -> tuple[np.ndarray, np.ndarray | None]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from graspgrid.io.poses_io import POS_COLS, QUAT_COLS

    try:
        f = pq.ParquetFile(pa.BufferReader(data))
        check_count(f.metadata.num_rows, max_grasps, "rows")
        names = set(f.schema_arrow.names)
        for c in (*POS_COLS, *QUAT_COLS):
            if c not in names:
                raise GraspSetError("missing column (a pose table has position_x/y/z and quat_w/x/y/z)", field=c)
        t = f.read(columns=[*POS_COLS, *QUAT_COLS, *(["score"] if "score" in names else [])])
    except (OSError, ValueError, pa.ArrowException) as e:  # ValueError: pyarrow's ArrowInvalid, a bad UTF-8 schema
        raise GraspSetError(f"not a readable Parquet file ({e})", field="file") from None
    cols = {}
    for c in t.column_names:
        col = t.column(c)
        if col.null_count:
            raise GraspSetError("null value", field=c, row=int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0]))
        try:
            cols[c] = col.to_numpy(zero_copy_only=False).astype(np.float64)
        except (ValueError, TypeError, pa.ArrowException):
            raise GraspSetError(f"must be numbers, got {col.type}", field=c) from None
    p = np.stack([cols[c] for c in POS_COLS], 1)
    q = np.stack([cols[c] for c in QUAT_COLS], 1)
    return from_quats(p, q, "poses"), checked_scores(cols.get("score"), len(p), "score")


def write_parquet(T: np.ndarray, s: np.ndarray | None) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from graspgrid.geometry.transforms import matrices_to_poses
    from graspgrid.io.poses_io import sample_table

    p, q = matrices_to_poses(T)
    table = sample_table(p, q, {"format": "grasp set"})
    if s is not None:
        table = table.append_column("score", pa.array(s, pa.float64()))
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    return buf.getvalue().to_pybytes()
