"""The Panda gripper description: frame, dimensions, closing region, and agreement with the ACRONYM mesh."""

from __future__ import annotations

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.gripper import Box, franka_panda, get_gripper


def test_acronym_frame_dimensions():
    g = franka_panda()
    assert g.max_opening == pytest.approx(0.0798, abs=1e-9)  # pads 0.08 m apart when open
    assert g.tcp_z == pytest.approx(0.10335, abs=1e-4)  # pad centre = Panda TCP 0.1034
    assert g.fingertip_z == pytest.approx(0.1122, abs=1e-9)
    # fingers along +-x, approach +z: left finger at +x, both ahead of the palm along z
    assert g.left_finger.center[0] > 0 > g.right_finger.center[0]
    assert g.left_finger.lo[2] < g.palm[0].hi[2] < g.pad_z[0]
    assert g.finger_travel * 2 == pytest.approx(g.max_opening)  # fingers meet at full closure


def test_closing_region_is_between_the_pads():
    g = franka_panda()
    r = g.closing_region
    np.testing.assert_allclose(r.lo, [g.right_finger.hi[0], g.pad_y[0], g.pad_z[0]])
    np.testing.assert_allclose(r.hi, [g.left_finger.lo[0], g.pad_y[1], g.pad_z[1]])
    # it touches each finger's inner face and overlaps no part's interior
    for part in g.collision_parts:
        overlap = np.minimum(r.hi, part.hi) - np.maximum(r.lo, part.lo)
        assert np.any(overlap <= 1e-12), part.name


def test_pads_sit_on_the_inner_faces():
    g = franka_panda()
    assert g.pad("left").lo[0] == pytest.approx(g.left_finger.lo[0])
    assert g.pad("right").hi[0] == pytest.approx(g.right_finger.hi[0])


def test_box_contains_and_corners():
    b = Box.from_bounds("b", (0, 0, 0), (1, 2, 3))
    assert b.contains(np.array([[0.5, 1, 1.5], [1, 2, 3], [1.01, 0, 0]])).tolist() == [True, True, False]
    assert b.corners().min(axis=0).tolist() == [0, 0, 0] and b.corners().max(axis=0).tolist() == [1, 2, 3]
    with pytest.raises(ValueError):
        Box.from_bounds("bad", (0, 0, 0), (1, 0, 1))


def test_content_hash_tracks_geometry_only():
    a, b = franka_panda(), franka_panda()
    assert a.content_hash() == b.content_hash()
    import dataclasses

    c = dataclasses.replace(a, pad_z=(0.095, 0.1122))
    assert c.content_hash() != a.content_hash()
    assert dataclasses.replace(a, notes="x").content_hash() == a.content_hash()


def test_unknown_gripper_is_a_spec_error():
    with pytest.raises(SpecError, match="unknown gripper"):
        get_gripper("robotiq")


def test_boxes_bound_the_acronym_collision_mesh():
    """The boxes are conservative: each ACRONYM mesh part lies inside its box, and the boxes are not much larger."""
    from tests.conftest import SHARED_DATA

    path = SHARED_DATA / "panda" / "acronym" / "franka_gripper_collision_mesh.stl"
    if not path.is_file():
        pytest.skip(f"needs ../shared/data (the ACRONYM gripper mesh, {path})")
    import trimesh

    g = franka_panda()
    parts = trimesh.load(path).split(only_watertight=False)
    boxes = {"left": g.left_finger, "right": g.right_finger, "palm": g.palm[0]}
    for part in parts:
        c = part.bounds.mean(axis=0)
        key = "palm" if abs(c[0]) < 0.02 else ("left" if c[0] > 0 else "right")
        box = boxes.pop(key)
        assert np.all(part.vertices >= box.lo - 1e-4) and np.all(part.vertices <= box.hi + 1e-4), key
        np.testing.assert_allclose(part.bounds, [box.lo, box.hi], atol=1e-4)
        assert np.prod(box.size) < 1.7 * part.volume, key
    assert not boxes
