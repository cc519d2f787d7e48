"""``contact_graspnet``: Contact-GraspNet's ``inference.py`` output (``pred_grasps_cam``: a pickled dict {segment:
(N,4,4)} or one array, ``scores`` alike), Panda-frame poses in the camera frame; read with the camera pose
``camera_to_object`` (4,4) [m] into the object frame and the reference gripper's hand frame (package docstring)."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspgrid.errors import GraspSetError
from graspgrid.grippers.description import GripperDescription
from graspgrid.io.grasp_formats.containers import npz_bytes, npz_member, open_zip
from graspgrid.io.grasp_formats.frames import panda_shift, tz
from graspgrid.io.grasp_formats.validate import check_count, checked, checked_scores


def _segments(v: Any, field: str) -> list[np.ndarray]:
    if isinstance(v, dict):
        out = []
        for k, a in v.items():
            if not isinstance(a, np.ndarray) or a.dtype.kind not in "biuf":
                raise GraspSetError(f"segment {k!r} is not a numeric array", field=field)
            out.append(a)
        return out
    return [v]


def read_contact_graspnet(data: bytes, max_grasps: int, gripper: GripperDescription, C: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(poses (N,4,4) [m], object frame, ``gripper``'s hand frame; scores or None); segments in the file's order."""
    z = open_zip(data)
    with z:
        g = npz_member(z, "pred_grasps_cam.npy", max_grasps, pickled_dict=True)
        s = npz_member(z, "scores.npy", max_grasps, pickled_dict=True) if "scores.npy" in z.namelist() else None
    gs = _segments(g, "pred_grasps_cam")
    if any(a.ndim != 3 or a.shape[1:] != (4, 4) for a in gs if a.size):
        raise GraspSetError(f"segments must be (N,4,4), got {[a.shape for a in gs]}", field="pred_grasps_cam")
    T = np.concatenate([a.reshape(-1, 4, 4) for a in gs]).astype(np.float64) if gs else np.zeros((0, 4, 4))
    check_count(len(T), max_grasps, "pred_grasps_cam")
    if s is not None:
        ss = _segments(s, "scores")
        if isinstance(g, dict) != isinstance(s, dict) or (isinstance(g, dict) and list(g) != list(s)):
            raise GraspSetError("must have the segments of pred_grasps_cam", field="scores")
        s = np.concatenate([np.asarray(a, np.float64).reshape(-1) for a in ss])
    T = C @ checked(T, "pred_grasps_cam") @ tz(panda_shift(gripper))
    return T, checked_scores(s, len(T), "scores")


def write_contact_graspnet(T: np.ndarray, s: np.ndarray | None, gripper: GripperDescription) -> bytes:
    """npz bytes (plain arrays, no pickle) of camera-frame poses ``T`` in ``gripper``'s frame, written in the Panda frame."""
    P = T @ tz(-panda_shift(gripper))  # the Panda frame of contact_graspnet
    return npz_bytes({"pred_grasps_cam": P, **({"scores": s} if s is not None else {})})
