"""Uploaded grippers in the object store: the normalized stored form, idempotent puts, lookup by id through a resolver of the store."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from graspgrid import grippers
from graspgrid.errors import ChunkFileError, SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.grippers import BUILTIN_GRIPPERS, GripperResolver, gripper_from_upload
from graspgrid.grippers.builtins import builtin_gripper, franka_panda
from graspgrid.grippers.description import franka_panda_boxes
from graspgrid.grippers.stored import description_from_stored, description_to_stored
from graspgrid.io.object_store import ObjectStore
from graspgrid.simulation.linkage import load_uploaded_gripper
from tests.gripper_files import LEFT_BOUNDS, box_stl, boxes_yaml, mesh_part


@pytest.mark.parametrize("make", [franka_panda, franka_panda_boxes], ids=["convex_parts", "boxes"])
def test_stored_form_rebuilds_the_same_description(make):
    desc = make()
    data = description_to_stored(desc)
    back = description_from_stored(data, desc.content_hash())
    assert back == desc and back.content_hash() == desc.content_hash() and back.notes == desc.notes
    assert description_to_stored(back) == data  # equal descriptions, equal bytes
    doc = json.loads(data)
    assert doc["summary"]["num_parts"] == 3 and doc["summary"]["kinematics"] == "prismatic"


def test_stored_copy_of_another_gripper_is_refused():
    data = description_to_stored(franka_panda_boxes())
    with pytest.raises(ChunkFileError, match="is not that gripper"):
        description_from_stored(data, "0123456789abcdef")
    with pytest.raises(ChunkFileError, match="unreadable"):
        description_from_stored(b'{"format": "something-else"}', "0123456789abcdef")


def test_put_is_idempotent_and_listed(tmp_path):
    store = ObjectStore(tmp_path / "store")
    desc = gripper_from_upload(boxes_yaml("store_test_a").encode(), {})
    gid, created = store.put_gripper(desc)
    assert created and gid == desc.content_hash()
    path = tmp_path / "store" / "grippers" / f"{gid}.json"
    first = path.stat().st_mtime_ns
    assert store.put_gripper(desc) == (gid, False)
    assert path.stat().st_mtime_ns == first  # not written again
    assert store.list_gripper_ids() == [gid]
    assert [p.name for p in (tmp_path / "store" / "grippers").iterdir()] == [f"{gid}.json"]  # one copy, no temporaries
    assert store.load_gripper(gid) == desc
    assert store.load_gripper("f" * 16) is None


def test_uploaded_gripper_resolves_by_id_through_the_stores_resolver(tmp_path):
    """A spec names the uploaded gripper by id and looks nothing up; a resolver of the store finds it (a fresh
    resolver, as in a fresh worker process); one without the store does not, whatever else this process opened."""
    from graspgrid.simulation.spec import SimulationSpec

    yaml_text = boxes_yaml("store_test_b", left=mesh_part("left_finger", "left_finger", "meshes/left.stl"))
    desc = gripper_from_upload(yaml_text.encode(), {"left.stl": box_stl(*LEFT_BOUNDS)})  # base name matches the path
    store = ObjectStore(tmp_path / "store")
    gid, _ = store.put_gripper(desc)
    grid = GridSpec.for_gripper(gid, GripperResolver(store=store), step=0.04, so3_level=0, chunk_size=512)
    assert grid == GridSpec(step=0.04, so3_level=0, chunk_size=512, gripper=gid, gripper_name="store_test_b")  # no lookup
    assert grid.gripper_description(ObjectStore(tmp_path / "store").grippers) == desc
    d = grid.to_dict()
    assert (d["gripper"], d["gripper_hash"], d["gripper_name"]) == (gid, gid, "store_test_b")
    assert GridSpec.from_dict(d) == grid and GridSpec.from_dict(d).content_hash() == grid.content_hash()
    assert SimulationSpec(gripper=gid).gripper_hash == gid
    with pytest.raises(SpecError, match="gripper_name: the uploaded gripper"):
        GridSpec(gripper=gid)  # a job records which gripper it was
    # built-in grids keep their dict (and hash): no gripper_name
    assert "gripper_name" not in GridSpec(gripper="franka_panda").to_dict()
    for resolver in (BUILTIN_GRIPPERS, GripperResolver(store=ObjectStore(tmp_path / "other"))):
        with pytest.raises(SpecError, match=f"unknown gripper '{gid}'"):
            grid.gripper_description(resolver)


def test_corrupt_store_copy_is_refused(tmp_path):
    store = ObjectStore(tmp_path / "store")
    desc = replace(franka_panda_boxes(), name="store_test_c")
    gid, _ = store.put_gripper(desc)
    path = tmp_path / "store" / "grippers" / f"{gid}.json"
    doc = json.loads(path.read_bytes())
    doc["description"]["hand_mass"] = 9.0
    path.write_text(json.dumps(doc))
    with pytest.raises(ChunkFileError, match="is not that gripper"):
        store.grippers.resolve(gid)


@pytest.mark.parametrize(
    "text,meshes,needle",
    [
        (boxes_yaml(extra="colour: red"), {}, "colour: Extra inputs are not permitted"),
        (
            boxes_yaml(left=mesh_part("left_finger", "left_finger", "left.stl")),
            {},
            "parts.left_finger.mesh: mesh 'left.stl' was not supplied",
        ),
        (boxes_yaml(), {"stray.stl": b"solid"}, "meshes: 'stray.stl' is not a mesh that a part names"),
        (boxes_yaml(extra="simulation: {model: mjcf, mjcf: hand.xml}"), {}, "simulation.model: an MJCF model is for linkage fingers"),
    ],
)
def test_upload_errors_name_the_field(text, meshes, needle):
    with pytest.raises(SpecError, match=needle):
        gripper_from_upload(text.encode(), meshes)


def _robotiq_upload() -> tuple[bytes, dict[str, bytes]]:
    d = grippers.DATA_DIR
    return (d / "robotiq_2f85.yaml").read_bytes(), {"robotiq_2f85_linkage.xml": (d / "robotiq_2f85_linkage.xml").read_bytes()}


def test_uploaded_linkage_gripper_keeps_its_mjcf_through_the_store():
    text, files = _robotiq_upload()
    desc = gripper_from_upload(text, files)
    builtin = builtin_gripper("robotiq_2f85")
    assert desc.simulation_mjcf == builtin.simulation_mjcf != ""
    assert desc.content_hash() == builtin.content_hash()
    back = description_from_stored(description_to_stored(desc), desc.content_hash())
    assert back.simulation_mjcf == desc.simulation_mjcf  # a worker rebuilding it can simulate the linkage


def test_linkage_mjcf_is_part_of_the_content_hash():
    desc = builtin_gripper("robotiq_2f85")
    other = replace(desc, simulation_mjcf=desc.simulation_mjcf.replace("<mujoco", "<!-- edited -->\n<mujoco", 1))
    assert other.content_hash() != desc.content_hash()


def test_uploaded_linkage_without_its_mjcf_or_with_a_broken_one_is_refused():
    text, _ = _robotiq_upload()
    with pytest.raises(SpecError, match=r"simulation\.mjcf: no MJCF file"):
        gripper_from_upload(text, {})
    with pytest.raises(SpecError, match="linkage MJCF does not load"):  # the upload gate builds it in MuJoCo
        load_uploaded_gripper(text, {"robotiq_2f85_linkage.xml": b"<mujoco><worldbody><body name='x'></mujoco>"})
