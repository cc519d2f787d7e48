"""Gripper files: loading (boxes, mesh files, inline vertices, frame conversion) and the errors that name the field."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import trimesh
import yaml

from graspgrid.errors import SpecError
from graspgrid.grippers import BUILTIN_GRIPPERS, gripper_from_file, gripper_from_text
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.grippers.description import Box, ConvexPart, franka_panda_boxes

BOXES = {
    "format": "graspgrid-gripper/1",
    "name": "panda_file",
    "tcp": [0, 0, 0.1034],
    "parts": [
        {"name": "palm", "body": "palm", "box": {"lo": [-0.1004, -0.0316, -0.0259], "hi": [0.1040, 0.0316, 0.0660]}},
        {"name": "left_finger", "body": "left_finger", "box": {"lo": [0.0399, -0.0105, 0.0585], "hi": [0.0664, 0.0105, 0.1122]}},
        {"name": "right_finger", "body": "right_finger", "box": {"lo": [-0.0664, -0.0105, 0.0585], "hi": [-0.0399, 0.0105, 0.1122]}},
    ],
    "pads": {
        "left": {"part": "left_finger", "lo": [0.0399, -0.0089, 0.0945], "hi": [0.0409, 0.0089, 0.1122]},
        "right": {"part": "right_finger", "lo": [-0.0409, -0.0089, 0.0945], "hi": [-0.0399, 0.0089, 0.1122]},
    },
    "kinematics": {"type": "prismatic", "travel": 0.0399},
    "max_opening": 0.0798,
    "grasp_force": 70,
    "masses": {"hand": 0.73, "finger": 0.015},
}


def _text(d) -> str:
    return yaml.safe_dump(d)


def test_a_box_file_is_the_box_panda():
    g, ref = gripper_from_text(_text(BOXES)), franka_panda_boxes()
    for a, b in zip(g.collision_parts, ref.collision_parts):
        assert isinstance(a, Box) and np.allclose(a.lo, b.lo) and np.allclose(a.hi, b.hi)
    assert g.closing_region == ref.closing_region and g.max_opening == pytest.approx(ref.max_opening)


def test_frame_conversion_and_millimetres(tmp_path):
    """The same gripper in millimetres with approach along file +x and closing along file +y."""
    d = copy.deepcopy(BOXES)
    perm = lambda v: [1000 * v[2], 1000 * v[0], -1000 * v[1]]  # hand (x, y, z) -> file (z, x, -y) in mm  # noqa: E731

    def box(lo, hi):
        a, b = np.array(perm(lo)), np.array(perm(hi))
        return {"lo": np.minimum(a, b).tolist(), "hi": np.maximum(a, b).tolist()}

    for p in d["parts"]:
        p["box"] = box(p["box"]["lo"], p["box"]["hi"])
    for s in ("left", "right"):
        d["pads"][s].update(box(d["pads"][s]["lo"], d["pads"][s]["hi"]))
    d.update(scale=0.001, tcp=perm(d["tcp"]), frame={"approach": [1, 0, 0], "closing": [0, 1, 0]}, max_opening=79.8)
    d["kinematics"]["travel"] = 39.9
    path = tmp_path / "g.yaml"
    path.write_text(_text(d))
    g, ref = gripper_from_file(path), franka_panda_boxes()
    for a, b in zip(g.collision_parts, ref.collision_parts):
        np.testing.assert_allclose(a.lo, b.lo, atol=1e-12)
        np.testing.assert_allclose(a.hi, b.hi, atol=1e-12)
    assert g.finger_travel == pytest.approx(0.0399)
    gid = g.content_hash()  # a file is read once and named by its id; a resolver handed it finds it
    assert BUILTIN_GRIPPERS.with_grippers(g).resolve(gid) is g


def test_mesh_and_inline_vertex_parts(tmp_path):
    d = copy.deepcopy(BOXES)
    finger = trimesh.creation.box(bounds=[[0.0399, -0.0105, 0.0585], [0.0664, 0.0105, 0.1122]])
    (tmp_path / "meshes").mkdir()
    finger.export(tmp_path / "meshes" / "left.stl")
    d["parts"][1] = {"name": "left_finger", "body": "left_finger", "mesh": "meshes/left.stl"}
    d["parts"][2] = {"name": "right_finger", "body": "right_finger", "vertices": (finger.vertices * [-1, 1, 1]).tolist()}
    (tmp_path / "g.yaml").write_text(_text(d))
    g = gripper_from_file(tmp_path / "g.yaml")
    assert isinstance(g.left_finger, ConvexPart) and isinstance(g.right_finger, ConvexPart)
    np.testing.assert_allclose(g.left_finger.lo, [0.0399, -0.0105, 0.0585])
    assert g.left_finger.volume == pytest.approx(finger.volume)
    # the same meshes supplied by name (an upload) instead of from disk
    g2 = gripper_from_text(_text(d), meshes={"meshes/left.stl": (tmp_path / "meshes" / "left.stl").read_bytes()})
    assert g2.content_hash() == g.content_hash()


def _bad(mutate, match, tmp_path=None):
    d = copy.deepcopy(BOXES)
    mutate(d)
    with pytest.raises(SpecError, match=match):
        gripper_from_text(_text(d), base_dir=tmp_path)


def test_unknown_keys_are_named():
    _bad(lambda d: d.update(colour="red"), "colour")
    _bad(lambda d: d["parts"][0].update(radius=1), r"parts\.0\.radius")
    _bad(lambda d: d["kinematics"].update(type="hinge"), "kinematics")


def test_fingers_that_overlap_when_open():
    def m(d):
        d["parts"][1]["box"]["lo"][0] = -0.045  # the left finger reaches through the right one

    _bad(m, "fingers overlap when open")

    def wide_links(d):  # a link of the left finger overlapping the right finger; the pads stay apart
        d["parts"].append({"name": "link", "body": "left_finger", "box": {"lo": [-0.05, -0.01, 0.06], "hi": [0.05, 0.01, 0.07]}})

    _bad(wide_links, "fingers overlap when open")


def test_zero_or_negative_opening():
    def m(d):
        d["parts"][1]["box"]["lo"][0] = -0.0399
        d["pads"]["left"]["lo"][0] = -0.0399

    _bad(m, "max_opening")
    _bad(lambda d: d.update(max_opening=0.05), "max_opening")


def test_pads_outside_the_fingers():
    def m(d):
        d["pads"]["left"]["hi"][2] = 0.15
        d["pads"]["right"]["hi"][2] = 0.15

    _bad(m, r"pads\.left: the pad lies outside")
    _bad(lambda d: d["pads"]["left"].update(part="palm"), r"pads\.left\.part")


def test_non_convex_and_non_closed_meshes(tmp_path):
    ell = trimesh.creation.box(bounds=[[0.0399, -0.0105, 0.0585], [0.0664, 0.0105, 0.1122]]).union(
        trimesh.creation.box(bounds=[[0.0399, -0.0105, 0.0585], [0.09, 0.0105, 0.065]])
    )
    ell.export(tmp_path / "ell.stl")
    _bad(lambda d: d["parts"][1].update(box=None, mesh="ell.stl"), "not convex", tmp_path)
    open_box = trimesh.creation.box(bounds=[[0.0399, -0.0105, 0.0585], [0.0664, 0.0105, 0.1122]])
    open_box.update_faces(np.arange(len(open_box.faces) - 2))
    open_box.export(tmp_path / "open.stl")
    _bad(lambda d: d["parts"][1].update(box=None, mesh="open.stl"), "not closed", tmp_path)
    _bad(lambda d: d["parts"][1].update(box=None, mesh="missing.stl"), "no mesh file", tmp_path)


def test_unknown_gripper_reference():
    with pytest.raises(SpecError, match="unknown built-in gripper"):
        builtin_gripper("no_such_gripper")
    with pytest.raises(SpecError, match="unknown gripper 'no_such_gripper'"):
        BUILTIN_GRIPPERS.resolve("no_such_gripper")
    with pytest.raises(SpecError, match=r"unknown gripper '/nonexistent/g\.yaml'"):
        BUILTIN_GRIPPERS.resolve("/nonexistent/g.yaml")  # a path is not a reference: files are read at the edge
    with pytest.raises(SpecError, match="does not exist"):
        gripper_from_file("/nonexistent/g.yaml")


def test_box_panda_outcomes_are_unchanged():
    """franka_panda_boxes on the default job's grid (builtin box, 2 cm / L = 1, all 125,440 poses): the counts
    the box Panda gave before grippers became data (measured then with the same filter)."""
    from graspgrid.filtering import make_filter, outcome_counts
    from graspgrid.geometry.grid import GridPlan, GridSpec
    from graspgrid.objects.catalog import resolve_object

    obj = resolve_object("builtin:box")
    spec = GridSpec(step=0.02, so3_level=1, gripper="franka_panda_boxes")
    plan = GridPlan.build(obj.bounds, spec)
    _, p, q = plan.poses(np.arange(plan.total))
    counts = outcome_counts(make_filter(obj, spec.gripper_description()).classify(p, q))
    assert counts == {"feasible": 10544, "empty": 16848, "collision": 98048}, counts
