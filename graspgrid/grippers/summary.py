"""A plain summary of a gripper description: what ``graspgrid gripper check`` prints and the figure annotates.

Every length in metres, in the ACRONYM hand frame (origin at the hand base, approach +z,
fingers closing along ±x, the left finger at +x).
"""

from __future__ import annotations

import numpy as np

from graspgrid.grippers.description import Box, GripperDescription, Part

BODIES = ("palm", "left_finger", "right_finger")


def parts_by_body(desc: GripperDescription) -> dict[str, tuple[Part, ...]]:
    """The collision parts of each rigid body: ``{"palm": (...), "left_finger": (...), "right_finger": (...)}``,
    each finger's pad carrier first."""
    return {"palm": tuple(desc.palm), "left_finger": desc.finger_parts("left"), "right_finger": desc.finger_parts("right")}


def tcp(desc: GripperDescription) -> np.ndarray:
    """(3,) tool centre point [m]: on the closing axis, at the pads' centre in y and z."""
    return np.array([0.0, sum(desc.pad_y) / 2, desc.tcp_z])


def _bounds(box: Part) -> dict:
    return {"lo": [round(float(v), 6) for v in box.lo], "hi": [round(float(v), 6) for v in box.hi]}


def gripper_summary(desc: GripperDescription) -> dict:
    """A JSON-ready summary of ``desc``: name, content hash, parts per body, pads, opening, kinematics.

    ``parts`` lists every collision part with its body, kind (``box`` or ``convex``, with its hull
    vertex count) and bounding box; ``pads`` are the 1 mm pad boxes on the open fingers' inner faces;
    ``closing_region`` is the box the filter tests for object volume (for linkage fingers the
    bounding box of the pads swept along ``pad_path``); ``simulation_model`` is ``generated`` (the
    MuJoCo hand built from the parts) or ``mjcf`` (the gripper file's linkage MJCF carrying the parts).
    """
    parts = []
    for body, members in parts_by_body(desc).items():
        for p in members:
            kind = {"kind": "box"} if isinstance(p, Box) else {"kind": "convex", "vertices": len(p.vertices)}
            parts.append({"name": p.name, "body": body, **kind, **_bounds(p)})
    out = {
        "name": desc.name,
        "hash": desc.content_hash(),
        "kinematics": desc.kinematics,
        "max_opening": round(desc.max_opening, 6),
        "finger_travel": round(desc.finger_travel, 6),
        "tcp": [round(float(v), 6) for v in tcp(desc)],
        "fingertip_z": round(desc.fingertip_z, 6),
        "parts": parts,
        "pads": {side: _bounds(desc.pad(side)) for side in ("left", "right")},
        "closing_region": _bounds(desc.closing_region),
        "grasp_force": desc.max_grasp_force,
        "closing_speed": desc.closing_speed or None,
        "masses": {"hand": desc.hand_mass, "finger": desc.finger_mass},
        # how the simulation builds the hand: from the parts, or the file's linkage MJCF with the parts on it
        "simulation_model": "mjcf" if getattr(desc, "simulation_mjcf", "") else "generated",
    }
    if desc.pad_path:
        out["pad_path"] = [[round(v, 6) for v in p] for p in desc.pad_path]
    return out
