"""``graspnet``: graspnetAPI's ``GraspGroup`` rows ((N,17) .npy: score, width, height, depth, rotation (9), translation
(3), object id), converted to and from the ACRONYM hand frame of one gripper by matching the approach, the closing
axis and the fingertip plane (package docstring: the formula)."""

from __future__ import annotations

import io

import numpy as np

from graspgrid.errors import GraspSetError
from graspgrid.grippers.description import GripperDescription
from graspgrid.io.grasp_formats.containers import npy_bytes, read_npy
from graspgrid.io.grasp_formats.validate import checked, checked_scores

GRASPNET_COLUMNS = 17
# graspnet hand axes in graspgrid's hand frame: hand x (closing) = graspnet y, hand y = graspnet z, hand z (approach) = graspnet x
_GRASPNET_TO_HAND = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def read_graspnet(data: bytes, max_grasps: int, gripper: GripperDescription, C: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """(poses (N,4,4) [m] in ``gripper``'s frame, mapped by the camera pose ``C`` when given; scores or None)."""
    a = np.asarray(read_npy(io.BytesIO(data), "grasp_array", max_grasps), np.float64)
    if a.ndim != 2 or a.shape[1] != GRASPNET_COLUMNS:
        raise GraspSetError(f"a graspnetAPI GraspGroup array is (N,17), got {a.shape}", field="grasp_array")
    bad = ~np.isfinite(a[:, 1:16]).all(1)
    if bad.any():
        raise GraspSetError("NaN or infinite value", field="grasp_array", row=int(np.flatnonzero(bad)[0]))
    T = np.zeros((len(a), 4, 4))
    T[:, :3, :3] = a[:, 4:13].reshape(-1, 3, 3)
    T[:, :3, 3] = a[:, 13:16]
    T[:, 3, 3] = 1
    T = checked(T, "grasp_array")
    approach = T[:, :3, 0]
    T[:, :3, 3] += (a[:, 3] - gripper.fingertip_z)[:, None] * approach  # fingertips stay where graspnet put them
    T[:, :3, :3] = T[:, :3, :3] @ _GRASPNET_TO_HAND
    if C is not None:
        T = C @ T
    s = a[:, 0]
    return T, None if np.isnan(s).all() else checked_scores(s, len(T), "score")


def graspnet_rows(T: np.ndarray, s: np.ndarray | None, gripper: GripperDescription) -> np.ndarray:
    """(N,17) graspnetAPI rows of hand poses ``T``: the translation at the TCP (depth = fingertip_z - tcp_z)."""
    depth = gripper.fingertip_z - gripper.tcp_z
    R = T[:, :3, :3] @ _GRASPNET_TO_HAND.T
    t = T[:, :3, 3] + (gripper.fingertip_z - depth) * T[:, :3, 2]
    a = np.empty((len(T), GRASPNET_COLUMNS))
    a[:, 0] = np.nan if s is None else s
    a[:, 1] = gripper.max_opening
    a[:, 2] = gripper.pad_y[1] - gripper.pad_y[0]
    a[:, 3] = depth
    a[:, 4:13] = R.reshape(-1, 9)
    a[:, 13:16] = t
    a[:, 16] = -1
    return a


def write_graspnet(T: np.ndarray, s: np.ndarray | None, gripper: GripperDescription) -> bytes:
    return npy_bytes(graspnet_rows(T, s, gripper))
