"""Rigid-transform helpers with the conventions used everywhere in graspgrid.

Conventions
-----------
* Lengths in metres, angles in radians.
* Quaternions are unit quaternions ordered ``(w, x, y, z)`` (scalar first), as in
  MuJoCo. scipy's :class:`~scipy.spatial.transform.Rotation` uses ``(x, y, z, w)``;
  convert with :func:`wxyz_to_xyzw` / :func:`xyzw_to_wxyz` at that boundary only.
* A grasp pose is the pose of the *hand frame* (ACRONYM convention: origin at the
  hand base, approach +z, fingers along ±x) expressed in the *object frame*:
  ``x_object = R @ x_hand + t``.

The conversions here are written element-wise (no BLAS) on purpose: grid bounds are
derived from them, and element-wise IEEE arithmetic gives the same bits on every
machine, which a BLAS-backed ``matmul`` does not promise.
"""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : (..., 4) float  quaternions (w, x, y, z); normalised here.

    Returns
    -------
    (..., 3, 3) float64 rotation matrices.
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.sqrt((q * q).sum(axis=-1, keepdims=True))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3), dtype=np.float64)
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) with w >= 0 of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=np.float64)
    flat = R.reshape(-1, 3, 3)
    q = xyzw_to_wxyz(Rotation.from_matrix(flat).as_quat())
    q = canonical_quat(q)
    return q.reshape(R.shape[:-2] + (4,))


def canonical_quat(q: np.ndarray) -> np.ndarray:
    """Pick the representative of ``±q`` with ``w >= 0`` (ties broken on x, y, z)."""
    q = np.array(q, dtype=np.float64, copy=True)
    flat = q.reshape(-1, 4)
    # first non-zero component decides the sign
    nz = np.abs(flat) > 1e-15
    first = np.argmax(nz, axis=1)
    sign = np.sign(flat[np.arange(len(flat)), first])
    sign[sign == 0] = 1.0
    flat *= sign[:, None]
    return flat.reshape(q.shape)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def poses_to_matrices(positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
    """(N,3) positions [m] and (N,4) quaternions (w,x,y,z) -> (N,4,4) homogeneous poses."""
    positions = np.asarray(positions, dtype=np.float64)
    T = np.zeros(positions.shape[:-1] + (4, 4), dtype=np.float64)
    T[..., :3, :3] = quat_to_matrix(quats)
    T[..., :3, 3] = positions
    T[..., 3, 3] = 1.0
    return T


def matrices_to_poses(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,4,4) homogeneous poses -> ((N,3) positions [m], (N,4) quaternions w,x,y,z)."""
    T = np.asarray(T, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"expected an (N,4,4) array of poses, got shape {T.shape}")
    R = T[:, :3, :3]
    err = np.abs(np.einsum("nij,nkj->nik", R, R) - np.eye(3)).max(initial=0.0)
    if err > 1e-6:
        raise ValueError(f"pose rotations are not orthonormal (max |R R^T - I| = {err:.2e})")
    return T[:, :3, 3].copy(), matrix_to_quat(R)
