"""The Panda gripper description: frame, dimensions, closing region, and agreement with the ACRONYM mesh."""

from __future__ import annotations

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.grippers.builtins import builtin_gripper, franka_panda
from graspgrid.grippers.description import Box, franka_panda_boxes


@pytest.mark.parametrize("make", [franka_panda, franka_panda_boxes], ids=["real", "boxes"])
def test_acronym_frame_dimensions(make):
    g = make()
    assert g.max_opening == pytest.approx(0.0798, abs=3e-4)  # pads 0.08 m apart when open
    assert g.tcp_z == pytest.approx(0.10335, abs=1e-4)  # pad centre = Panda TCP 0.1034
    assert g.fingertip_z == pytest.approx(0.1122, abs=1e-4)
    # fingers along +-x, approach +z: left finger at +x, both ahead of the palm along z
    assert g.left_finger.center[0] > 0 > g.right_finger.center[0]
    assert g.left_finger.lo[2] < g.palm[0].hi[2] < g.pad_z[0]
    assert g.finger_travel * 2 == pytest.approx(g.max_opening, abs=3e-4)  # fingers meet at full closure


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
    with pytest.raises(SpecError, match="unknown built-in gripper 'robotiq'"):
        builtin_gripper("robotiq")


def test_boxes_bound_the_acronym_collision_mesh():
    """The boxes are conservative: each ACRONYM mesh part lies inside its box, and the boxes are not much larger."""
    from tests.conftest import SHARED_DATA

    path = SHARED_DATA / "panda" / "acronym" / "franka_gripper_collision_mesh.stl"
    if not path.is_file():
        pytest.skip(f"needs ../shared/data (the ACRONYM gripper mesh, {path})")
    import trimesh

    g = franka_panda_boxes()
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


def test_real_panda_parts_are_the_acronym_mesh_hulls():
    """franka_panda's three parts are the convex hulls of ACRONYM's collision mesh parts (0.1 µm rounding)."""
    from tests.conftest import SHARED_DATA

    path = SHARED_DATA / "panda" / "acronym" / "franka_gripper_collision_mesh.stl"
    if not path.is_file():
        pytest.skip(f"needs ../shared/data (the ACRONYM gripper mesh, {path})")
    import trimesh

    g = franka_panda()
    mine = {p.name: p for p in g.collision_parts}
    for part in trimesh.load(path).split(only_watertight=False):
        c = part.bounds.mean(axis=0)
        key = "palm" if abs(c[0]) < 0.02 else ("left_finger" if c[0] > 0 else "right_finger")
        p = mine.pop(key)
        np.testing.assert_allclose(p.lo, part.bounds[0], atol=1e-7)
        np.testing.assert_allclose(p.hi, part.bounds[1], atol=1e-7)
        assert p.volume == pytest.approx(part.convex_hull.volume, rel=1e-4), key
        assert p.contains(part.vertices + (np.asarray(p.center) - part.vertices) * 1e-4).all(), key
    assert not mine


@pytest.mark.parametrize("name", ["franka_panda", "franka_panda_boxes", "umi_gripper", "robotiq_2f85"])
def test_builtin_grippers_in_the_acronym_frame(name):
    g = builtin_gripper(name)
    assert g.max_opening > 0.07 and g.left_finger.center[0] > 0 > g.right_finger.center[0]
    r = g.closing_region
    assert r.lo[0] < 0 < r.hi[0] and r.lo[2] > 0  # between the fingers, ahead of the hand base
    for part in g.collision_parts:
        # certificate boxes: inner boxes inside the part, cover boxes holding all of it
        for b in part.inner_boxes():
            assert part.contains(b.corners()).all(), part.name
        verts = part.mesh_arrays()[0]
        inside_cover = np.zeros(len(verts), bool)
        for b in part.cover_boxes():
            inside_cover |= b.contains(verts)
        assert inside_cover.all(), part.name
    # the left pad carrier's inner face is the pad
    assert g.pad("left").lo[0] == pytest.approx(g.left_finger.lo[0])
    assert builtin_gripper(name).content_hash() == g.content_hash()


def test_grippers_differ_by_hash():
    hashes = {builtin_gripper(n).content_hash() for n in ("franka_panda", "franka_panda_boxes", "umi_gripper", "robotiq_2f85")}
    assert len(hashes) == 4


def test_linkage_closing_region_holds_the_swept_pads():
    g = builtin_gripper("robotiq_2f85")
    assert g.kinematics == "linkage" and len(g.pad_path) >= 3
    path = np.asarray(g.pad_path)
    assert path[-1, 0] < path[0, 0] - 0.03  # the pad moves inward by more than 3 cm
    r = g.closing_region
    shift = path - path[0]
    pad = g.pad("left")
    assert np.all(pad.lo + shift >= r.lo - 2e-3) and np.all(pad.hi + shift <= r.hi + 2e-3)
    assert abs(path[:, 2].max() - path[:, 2].min()) > 1e-3  # an arc, not a straight line
