"""Test helpers: gripper files as text (the box Panda, ``franka_panda_boxes``, written as a gripper file) and part meshes."""

from __future__ import annotations

import trimesh

PALM = "{name: palm, body: palm, box: {lo: [-0.1004, -0.0316, -0.0259], hi: [0.1040, 0.0316, 0.0660]}}"
LEFT = "{name: left_finger, body: left_finger, box: {lo: [0.0399, -0.0105, 0.0585], hi: [0.0664, 0.0105, 0.1122]}}"
RIGHT = "{name: right_finger, body: right_finger, box: {lo: [-0.0664, -0.0105, 0.0585], hi: [-0.0399, 0.0105, 0.1122]}}"
LEFT_BOUNDS = ((0.0399, -0.0105, 0.0585), (0.0664, 0.0105, 0.1122))


def boxes_yaml(
    name: str = "uploaded_panda_boxes", *, left: str = LEFT, right: str = RIGHT, extra: str = "", max_opening: float = 0.0798
) -> str:
    """``franka_panda_boxes`` as a gripper file named ``name`` (parts replaceable, extra top-level lines appended)."""
    return f"""format: graspgrid-gripper/1
name: {name}
tcp: [0, 0, 0.1034]
parts:
  - {PALM}
  - {left}
  - {right}
pads:
  left: {{part: left_finger, lo: [0.0399, -0.0089, 0.0945], hi: [0.0409, 0.0089, 0.1122]}}
  right: {{part: right_finger, lo: [-0.0409, -0.0089, 0.0945], hi: [-0.0399, 0.0089, 0.1122]}}
kinematics: {{type: prismatic, travel: 0.0399}}
max_opening: {max_opening}
grasp_force: 70
masses: {{hand: 0.73, finger: 0.015}}
{extra}"""


def box_stl(lo, hi) -> bytes:
    """A closed box mesh between corners ``lo`` and ``hi`` [m], as binary STL."""
    return trimesh.creation.box(bounds=[lo, hi]).export(file_type="stl")


def two_boxes_stl(lo, hi) -> bytes:
    """A closed but non-convex mesh: the bottom and top thirds of the box ``lo``..``hi`` (a gap between)."""
    z0, z1 = lo[2], hi[2]
    third = (z1 - z0) / 3
    a = trimesh.creation.box(bounds=[lo, (hi[0], hi[1], z0 + third)])
    b = trimesh.creation.box(bounds=[(lo[0], lo[1], z1 - third), hi])
    return trimesh.util.concatenate([a, b]).export(file_type="stl")


def mesh_part(name: str, body: str, path: str) -> str:
    return f"{{name: {name}, body: {body}, mesh: {path}}}"
