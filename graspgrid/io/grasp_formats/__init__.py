"""Grasp sets in the file formats grasp learners write, read from bytes into the ACRONYM hand frame of one gripper.

An uploaded grasp set is data (never a path): :func:`read_grasp_set` parses the bytes, checks every row, converts
the format's gripper frame into the ACRONYM hand frame of the reference's gripper ``g`` (origin at the hand base,
approach +z, fingers along ±x, metres, object frame; :mod:`graspgrid.geometry.transforms`) and returns the whole set
or raises :class:`~graspgrid.errors.GraspSetError` naming the field and the row: never a partial set.
:func:`write_grasp_set` is the inverse. Every row must be finite and its rotation a proper rotation to 1e-6
(``|RᵀR - I|`` and ``det R = 1``; homogeneous rows ``[0, 0, 0, 1]``); it is then re-orthonormalised (polar
decomposition), so downstream code sees exact rotations. Scores, where a format has them, are kept ((N,) float64).

Frames (``T_g`` below is the pose in ``g``'s hand frame; ``Tz(d)`` a translation by d along the hand's z). Two
frames are "Panda frames": the Franka hand's base with approach +z and fingers ±x, as in ACRONYM and
Contact-GraspNet. A Panda-frame grasp is given to another gripper by keeping its axes and its TCP (the point
between the pads): ``T_g = T_panda @ Tz(P - G)`` with P, G the pad centres' heights (``tcp_z``) of graspgrid's
``franka_panda`` and of ``g`` — the identity for the Panda itself.

* ``acronym_h5`` — ACRONYM's HDF5 (NVlabs/acronym ``acronym_tools/acronym.py`` ``load_grasps``: ``grasps/transforms``
  (N,4,4), the object-frame hand pose; graspgrid's ``export --format acronym`` writes the same,
  :mod:`graspgrid.io.export`). ``gripper/type`` names the hand: ``"panda"`` (or absent: ACRONYM's data set is all
  Panda) is a Panda frame; the reference gripper's own name (``ACRONYM_GRIPPERS`` spelling) is ``g``'s frame; any
  other hand is refused. Scores: an optional ``grasps/scores`` (N,) (graspgrid's addition; ACRONYM has none).
* ``graspgen`` — GraspGen's grasp files, two layouts: the data set's JSON (``object{file, scale}``,
  ``grasps{transforms, object_in_gripper}``; what ``export --format graspgen`` writes; scores from an optional
  ``grasps.confidence``) and GraspGen's inference output, the Isaac grasp YAML of NVlabs/GraspGen
  ``grasp_gen/dataset/eval_utils.py`` ``save_to_isaac_grasp_format`` (``format: isaac_grasp``; per grasp
  ``position`` (3,), ``orientation {w, xyz}``, ``confidence`` -> score). GraspGen's gripper configs
  (``config/grippers/*.yaml``: ``grasp_frame: base_frame``, ``approach_direction: [0, 0, 1]``, pads at ±x) put the
  grasp frame at the hand base, approach +z, closing along x: the ACRONYM convention of that gripper, so the poses
  are taken as ``g``'s frame (the set must have been made for the reference's gripper). Written as the JSON, with
  ``object_in_gripper`` all true (GraspGen reads it as the mask of positives) and the scores as ``confidence``.
* ``npz`` — graspgrid's ``export --format npz``: ``transforms`` (N,4,4) in ``g``'s frame; optional ``scores`` (N,).
* ``parquet`` — graspgrid's pose tables (:mod:`graspgrid.io.poses_io`: chunk files, ``sample``/``simulate``
  outputs): ``position_x/y/z`` [m] and unit ``quat_w/x/y/z`` in ``g``'s frame; optional ``score`` column.
* ``npy`` — a plain numeric (N,4,4) array in ``g``'s frame; no scores.
* ``graspnet`` — graspnetAPI's ``GraspGroup`` array (graspnet/graspnetAPI ``graspnetAPI/grasp.py``; saved with
  ``GraspGroup.save_npy``: an (N,17) ``.npy``): columns score, width, height, depth, rotation (9, row-major),
  translation (3), object id. Its gripper (``graspnetAPI/utils/utils.py`` ``plot_gripper_pro_max``): approach
  along the rotation's +x, the fingers at ±width/2 along +y, height along z, and the translation is the
  grasp point with the fingertips ``depth`` ahead of it along the approach. Converted by matching the approach,
  the closing axis and the fingertip plane: ``R_g = R @ [[0,0,1],[1,0,0],[0,1,0]]`` (hand x = graspnet y, y = z,
  z = x) and hand base = ``t + (depth - F) * approach`` with F = ``g.fingertip_z`` (the finger depth). Width and
  height do not move the pose. Written with width = ``g.max_opening``, height = ``g``'s pad width (y), depth =
  F - ``g.tcp_z`` (the translation at the TCP), object id -1, and score NaN when the set has none (a score column
  of NaN only reads back as no scores). GraspNet predictions are in the camera frame: give ``camera_to_object``
  and they are mapped into the object frame (optional here; without it the rows are taken as object frame).
* ``contact_graspnet`` — Contact-GraspNet's ``inference.py`` output ``np.savez(... pred_grasps_cam=, scores=,
  contact_pts=)``: ``pred_grasps_cam`` a dict {segment id: (N,4,4)} (a pickled object array) or one (N,4,4) array,
  ``scores`` alike ((N,)); poses in the *camera* frame, in the Panda frame (NVlabs/contact_graspnet
  ``contact_graspnet/contact_graspnet.py`` ``build_6d_grasp``: rotation columns (base dir, approach × base,
  approach) = fingers ±x, approach +z, origin ``gripper_depth = 0.1034`` m behind the contact: the hand base).
  ``camera_to_object`` (4,4) [m], required: ``T_object = camera_to_object @ T_cam``. The dict is unpickled with an
  unpickler that builds only numpy arrays (no other callable can be named by the file); segments are concatenated
  in the file's order. Written as plain arrays (no pickle).

:func:`detect_format` tells the format from the bytes (HDF5, Parquet, npy and zip signatures; an npy's shape;
an npz's member names; JSON / Isaac YAML text), the file name's suffix only as a hint for text.

Untrusted input: every size is checked against ``max_grasps`` before the rows are read (an HDF5 dataset's shape,
an npy header, a Parquet footer; a pickled member's size), YAML aliases are refused, pickles build arrays only,
and every parser error of a corrupt file becomes a GraspSetError (field ``file`` or the member's name).
Modules: :mod:`~.grasp_set` (the value, the format names), :mod:`~.frames` and :mod:`~.validate` (what every
format shares), :mod:`~.containers` (npy / npz / pickle reading), one module a format family (:mod:`~.acronym_h5`,
:mod:`~.graspgen`, :mod:`~.ours`: npz, parquet, npy; :mod:`~.graspnet`, :mod:`~.contact_graspnet`), :mod:`~.detect`.
"""

from __future__ import annotations

import numpy as np

from graspgrid.errors import GraspSetError
from graspgrid.grippers.description import GripperDescription
from graspgrid.io.grasp_formats.acronym_h5 import ACRONYM_GRIPPERS, read_h5, write_h5
from graspgrid.io.grasp_formats.contact_graspnet import read_contact_graspnet, write_contact_graspnet
from graspgrid.io.grasp_formats.detect import detect_format
from graspgrid.io.grasp_formats.frames import panda_shift
from graspgrid.io.grasp_formats.grasp_set import FORMATS, SUFFIXES, GraspSet
from graspgrid.io.grasp_formats.graspgen import graspgen_json, read_graspgen, write_graspgen
from graspgrid.io.grasp_formats.graspnet import GRASPNET_COLUMNS, read_graspnet, write_graspnet
from graspgrid.io.grasp_formats.ours import read_npy_poses, read_npz, read_parquet, write_npy, write_npz, write_parquet
from graspgrid.io.grasp_formats.validate import ROT_TOL, camera, check_count


def read_grasp_set(
    data: bytes,
    fmt: str | None = None,
    *,
    gripper: GripperDescription,
    camera_to_object: np.ndarray | None = None,
    max_grasps: int = 1_000_000,
    name: str = "",
) -> GraspSet:
    """Parse ``data`` (format ``fmt``, or detected) into a :class:`GraspSet` in ``gripper``'s ACRONYM hand frame.

    See the module docstring for each format's frame. Raises GraspSetError (field, row) for anything unusable.
    """
    if not data:
        raise GraspSetError("the file is empty", field="file")
    fmt = detect_format(data, name or None) if fmt is None else fmt
    if fmt not in FORMATS:
        raise GraspSetError(f"unknown format {fmt!r}; formats: {', '.join(FORMATS)}", field="format")
    C = camera(camera_to_object, fmt == "contact_graspnet")
    s: np.ndarray | None
    if fmt == "acronym_h5":
        T, s = read_h5(data, gripper, max_grasps)
    elif fmt == "graspgen":
        T, s = read_graspgen(data, max_grasps)
    elif fmt == "npz":
        T, s = read_npz(data, max_grasps)
    elif fmt == "parquet":
        T, s = read_parquet(data, max_grasps)
    elif fmt == "npy":
        T, s = read_npy_poses(data, max_grasps)
    elif fmt == "graspnet":
        T, s = read_graspnet(data, max_grasps, gripper, C)
    else:
        assert C is not None
        T, s = read_contact_graspnet(data, max_grasps, gripper, C)
    if fmt not in ("graspnet", "contact_graspnet") and C is not None:
        T = C @ T  # any format may be given in a camera frame
    check_count(len(T), max_grasps, "grasps")
    T = np.ascontiguousarray(T, np.float64)
    T.setflags(write=False)
    if s is not None:
        s = np.ascontiguousarray(s, np.float64)
        s.setflags(write=False)
    return GraspSet(T, s, fmt, name)


def write_grasp_set(gs: GraspSet, fmt: str, *, gripper: GripperDescription, camera_to_object: np.ndarray | None = None) -> bytes:
    """``gs`` as the bytes of a ``fmt`` file, in that format's frame (module docstring): :func:`read_grasp_set`'s inverse.

    ``camera_to_object``: write camera-frame poses (required for ``contact_graspnet``).
    """
    if fmt not in FORMATS:
        raise GraspSetError(f"unknown format {fmt!r}; formats: {', '.join(FORMATS)}", field="format")
    C = camera(camera_to_object, fmt == "contact_graspnet")
    T = np.asarray(gs.poses, np.float64)
    if C is not None:
        T = np.linalg.inv(C) @ T  # object -> camera frame
    s = None if gs.scores is None else np.asarray(gs.scores, np.float64)
    if fmt == "acronym_h5":
        return write_h5(T, s, gripper)
    if fmt == "graspgen":
        return write_graspgen(T, s, gs.name, gripper)
    if fmt == "npz":
        return write_npz(T, s)
    if fmt == "parquet":
        return write_parquet(T, s)
    if fmt == "npy":
        return write_npy(T)
    if fmt == "graspnet":
        return write_graspnet(T, s, gripper)
    return write_contact_graspnet(T, s, gripper)


__all__ = [
    "ACRONYM_GRIPPERS",
    "FORMATS",
    "GRASPNET_COLUMNS",
    "ROT_TOL",
    "SUFFIXES",
    "GraspSet",
    "GraspSetError",
    "detect_format",
    "graspgen_json",
    "panda_shift",
    "read_grasp_set",
    "write_grasp_set",
]
