"""``acronym_h5``: ACRONYM's HDF5 grasp files (``grasps/transforms`` (N,4,4), optional ``grasps/scores`` (N,),
``gripper/type``), read into and written from the ACRONYM hand frame of one gripper (package docstring: frames)."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from graspgrid.errors import GraspSetError
from graspgrid.grippers.description import GripperDescription
from graspgrid.io.grasp_formats.frames import panda_shift, tz
from graspgrid.io.grasp_formats.validate import check_count, checked, checked_scores

ACRONYM_GRIPPERS = {"franka_panda": "panda", "franka_panda_boxes": "panda"}  # graspgrid gripper name -> gripper/type


def read_h5(data: bytes, gripper: GripperDescription, max_grasps: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(poses (N,4,4) in ``gripper``'s frame [m], scores (N,) or None) of an ACRONYM file's bytes."""
    import h5py

    try:
        f = h5py.File(io.BytesIO(data), "r")
    except (OSError, ValueError) as e:
        raise GraspSetError(f"not a readable HDF5 file ({e})", field="file") from None
    try:
        T, s, hand = _h5_arrays(f, max_grasps)
    except (OSError, ValueError, TypeError, KeyError, RuntimeError, UnicodeDecodeError) as e:  # h5py's errors of a corrupt file
        raise GraspSetError(f"corrupt HDF5 file ({type(e).__name__}: {e})", field="file") from None
    finally:
        f.close()
    T = checked(T, "grasps/transforms")
    try:
        hand = hand.decode() if isinstance(hand, bytes) else (None if hand is None else str(hand))
    except UnicodeDecodeError:
        raise GraspSetError("not UTF-8 text", field="gripper/type") from None
    own = ACRONYM_GRIPPERS.get(gripper.name, gripper.name)
    if hand not in (own, gripper.name):
        if hand not in (None, "panda"):
            raise GraspSetError(f"grasps for the {hand!r} hand, not the reference's {gripper.name!r}", field="gripper/type")
        T = T @ tz(panda_shift(gripper))
    return T, checked_scores(s, len(T), "grasps/scores")


def _h5_arrays(f, max_grasps: int) -> tuple[np.ndarray, np.ndarray | None, Any]:
    """(transforms, scores or None, gripper/type or None) of an open ACRONYM file; the row count checked first."""
    import h5py

    if "grasps/transforms" not in f:
        raise GraspSetError("missing (not an ACRONYM grasp file)", field="grasps/transforms")
    d = f["grasps/transforms"]
    if not isinstance(d, h5py.Dataset) or d.ndim != 3 or d.shape[1:] != (4, 4):
        raise GraspSetError(f"must be (N,4,4), got {getattr(d, 'shape', None)}", field="grasps/transforms")
    check_count(d.shape[0], max_grasps, "grasps/transforms")  # before reading: a compressed dataset can be large
    T = np.asarray(d[()], np.float64)
    s = np.asarray(f["grasps/scores"][()]) if "grasps/scores" in f else None
    hand = f["gripper/type"][()] if "gripper/type" in f else None
    return T, s, hand


def write_h5(T: np.ndarray, s: np.ndarray | None, gripper: GripperDescription) -> bytes:
    """The bytes of an ACRONYM file of poses ``T`` (N,4,4) [m] in ``gripper``'s frame, its name as ``gripper/type``."""
    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.create_dataset("grasps/transforms", data=T)
        if s is not None:
            f.create_dataset("grasps/scores", data=s)
        f.create_dataset("gripper/type", data=ACRONYM_GRIPPERS.get(gripper.name, gripper.name), dtype=h5py.string_dtype("utf-8"))
    return buf.getvalue()
