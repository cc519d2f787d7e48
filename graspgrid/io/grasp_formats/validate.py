"""Row checks every reader shares: poses are finite proper rigid transforms (to :data:`ROT_TOL`), re-orthonormalised;
scores finite, one per grasp; counts within ``max_grasps``; the camera pose a (4,4) rigid transform [m].

Each raises :class:`~graspgrid.errors.GraspSetError` naming the field and the first bad row.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from graspgrid.errors import GraspSetError

ROT_TOL = 1e-6


def checked(T: np.ndarray, field: str, *, single: bool = False) -> np.ndarray:
    """(N,4,4) float64 proper rigid transforms, re-orthonormalised; GraspSetError naming the first bad row."""
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise GraspSetError(f"must be (N,4,4) poses, got shape {T.shape}", field=field)
    T = np.array(T, np.float64)

    def bad(mask: np.ndarray, why: str):
        k = int(np.flatnonzero(mask)[0])
        raise GraspSetError(why.format(k=k), field=field, row=None if single else k)

    finite = np.isfinite(T).all(axis=(1, 2))
    if not finite.all():
        bad(~finite, "NaN or infinite value")
    last = np.abs(T[:, 3] - [0, 0, 0, 1]).max(axis=1, initial=0.0) > ROT_TOL
    if last.any():
        bad(last, "the last row of a homogeneous transform must be [0, 0, 0, 1]")
    R = T[:, :3, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2), initial=0.0)
    with np.errstate(all="ignore"):  # huge entries overflow det: the row is refused below either way
        det = np.linalg.det(R) if len(R) else np.zeros(0)
    off = (err > ROT_TOL) | (np.abs(det - 1) > ROT_TOL)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise GraspSetError(
            f"rotation matrix is not orthonormal (det {det[k]:.6g}, max |RᵀR - I| {err[k]:.2g})", field=field, row=None if single else k
        )
    U, _, Vt = np.linalg.svd(R)
    T[:, :3, :3] = U @ Vt  # the nearest rotation: errors up to 1e-6 removed, exact rotations kept to ~1e-16
    T[:, 3] = [0, 0, 0, 1]
    return T


def checked_scores(s: Any, n: int, field: str) -> np.ndarray | None:
    """(n,) float64 finite scores, or None when ``s`` is None."""
    if s is None:
        return None
    try:
        a = np.asarray(s, np.float64).reshape(-1) if np.ndim(s) else np.asarray([s], np.float64)
    except (TypeError, ValueError):
        raise GraspSetError("not numbers", field=field) from None
    if len(a) != n:
        raise GraspSetError(f"{len(a)} scores for {n} grasps", field=field)
    bad = ~np.isfinite(a)
    if bad.any():
        raise GraspSetError("NaN or infinite score", field=field, row=int(np.flatnonzero(bad)[0]))
    return a


def check_count(n: int, max_grasps: int, field: str) -> None:
    """Refuse an empty set, or one over ``max_grasps`` (checked before the rows are read wherever the size is known)."""
    if n > max_grasps:
        raise GraspSetError(f"{n:,} grasps is over the limit of {max_grasps:,}", field=field)
    if n == 0:
        raise GraspSetError("the file holds no grasps", field=field)


def from_quats(p: np.ndarray, q: np.ndarray, field: str) -> np.ndarray:
    """(N,4,4) checked poses of positions ``p`` (N,3) [m] and unit quaternions ``q`` (N,4) w,x,y,z."""
    from graspgrid.geometry.transforms import poses_to_matrices

    bad = ~(np.isfinite(p).all(1) & np.isfinite(q).all(1))
    if bad.any():
        raise GraspSetError("NaN or infinite value", field=field, row=int(np.flatnonzero(bad)[0]))
    off = np.abs(np.linalg.norm(q, axis=1) - 1) > ROT_TOL
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise GraspSetError(f"quaternion is not a unit quaternion (norm {np.linalg.norm(q[k]):.6g})", field=field, row=k)
    return checked(poses_to_matrices(p, q), field)


def camera(camera_to_object, required: bool) -> np.ndarray | None:
    """The checked (4,4) camera pose in the object frame [m], or None when not given (and not ``required``)."""
    if camera_to_object is None:
        if required:
            raise GraspSetError("required for this format: the (4,4) camera pose in the object frame [m]", field="camera_to_object")
        return None
    try:
        C = np.asarray(camera_to_object, np.float64)
    except (TypeError, ValueError):
        raise GraspSetError("not a numeric (4,4) array", field="camera_to_object") from None
    if C.shape != (4, 4):
        raise GraspSetError(f"must be (4,4), got {C.shape}", field="camera_to_object")
    return checked(C[None], "camera_to_object", single=True)[0]
