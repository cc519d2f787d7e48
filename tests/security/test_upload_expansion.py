"""Uploads that explode after parsing: pure-core tests (no server).

* A GLB whose scene-graph nodes form a cycle gave HTTP 500 (trimesh's ``Scene.dump`` raised
  "Iteration limit exceeded" outside ``load_object``'s ``try``); one with 200,000 nodes instancing
  one box took minutes and gigabytes before its 422. Now :mod:`graspgrid.objects.limits` reads the GLB
  container and JSON first and refuses cycles, shared children, too many nodes and too many
  vertices / instances after instancing, in milliseconds, with a typed MeshError naming the reason.
* A gripper YAML nested 50,000 deep gave 500 (RecursionError); an alias bomb expanded. Now the
  parser's events are scanned first: nesting over 32 levels and anchors / aliases are SpecErrors.
* A gripper with NaN in a box, ``grasp_force: 1e400``, a 2 m part or a zero mass was accepted and
  stored, then failed every job in MuJoCo. Now each is a SpecError naming the field.
"""

from __future__ import annotations

import io
import json
import struct
import time

import numpy as np
import pytest
import trimesh

from graspgrid.errors import DeterministicError, MeshError, SpecError, UnreadableMeshError
from graspgrid.grippers import MAX_YAML_DEPTH, gripper_from_text, gripper_from_upload
from graspgrid.grippers.builtins import builtin_gripper, builtin_names
from graspgrid.objects import limits as mesh_limits
from graspgrid.objects.limits import MAX_GLTF_INSTANCES, MAX_GLTF_NODES, MAX_GLTF_VERTICES, check_gltf
from graspgrid.objects.mesh import load_object
from tests.gripper_files import LEFT, PALM, boxes_yaml

# ----------------------------------------------------------------------------- GLB builders


def glb(doc: dict, binary: bytes = b"") -> bytes:
    """A GLB container: 12-byte header, the JSON chunk, and a BIN chunk when ``binary`` is given."""
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if binary:
        chunks += struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def mesh_doc(mesh: trimesh.Trimesh, nodes: list[dict], roots: list[int], primitives: int = 1) -> tuple[dict, bytes]:
    """glTF JSON with one mesh (``primitives`` primitives sharing ``mesh``'s buffers) and the given nodes."""
    v = np.asarray(mesh.vertices, "<f4")
    f = np.asarray(mesh.faces, "<u4")
    vb, fb = v.tobytes(), f.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": roots}],
        "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}] * primitives}],
        "buffers": [{"byteLength": len(vb) + len(fb)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(vb)},
            {"buffer": 0, "byteOffset": len(vb), "byteLength": len(fb)},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3", "min": v.min(0).tolist(), "max": v.max(0).tolist()},
            {"bufferView": 1, "componentType": 5125, "count": f.size, "type": "SCALAR"},
        ],
    }
    return doc, vb + fb


def box_glb(nodes: list[dict], roots: list[int], primitives: int = 1) -> bytes:
    return glb(*mesh_doc(trimesh.creation.box(extents=(0.05, 0.05, 0.05)), nodes, roots, primitives))


def refused(data: bytes, error=MeshError, file_type: str = "glb") -> str:
    """The message of the typed error ``load_object`` raises for ``data`` (timed, not asserted)."""
    t = time.perf_counter()
    with pytest.raises(error) as e:
        load_object(data, file_type=file_type)
    print(f"{len(data):,} bytes refused in {time.perf_counter() - t:.4f} s: {e.value}")
    assert isinstance(e.value, DeterministicError)  # the service answers 422, not 500
    return str(e.value)


# ----------------------------------------------------------------------------- GLB: structure


def test_a_two_node_cycle_is_refused_naming_it():
    # node 0 is the root and holds the mesh; nodes 1 and 2 are each other's child (a detached cycle)
    msg = refused(box_glb([{"mesh": 0}, {"mesh": 0, "children": [2]}, {"mesh": 0, "children": [1]}], [0]), UnreadableMeshError)
    assert msg.startswith("GLB: ") and "is its own ancestor (cycle)" in msg and "node 1" in msg


def test_a_cycle_through_the_scene_root_is_refused():
    # trimesh's Scene.dump raised "Iteration limit exceeded" on this one: the 500 of the finding
    msg = refused(box_glb([{"mesh": 0, "children": [1]}, {"mesh": 0, "children": [0]}], [0]))
    assert "GLB: node 0 is its own ancestor (cycle)" in msg


def test_a_node_that_is_its_own_child_is_refused():
    msg = refused(box_glb([{"mesh": 0, "children": [0]}], [0]))
    assert "GLB: node 0 is its own child (cycle)" in msg


def test_more_nodes_than_the_limit_are_refused_before_anything_else():
    assert MAX_GLTF_NODES == 10_000
    n = 20_001
    nodes = [{"children": list(range(1, n))}] + [{"mesh": 0} for _ in range(n - 1)]
    msg = refused(box_glb(nodes, [0]))
    assert "GLB: 20,001 nodes, more than the limit of 10,000" in msg


def test_a_tree_sharing_children_is_refused_as_two_parents():
    # 6 levels of 10 nodes, every node of a level the parent of all 10 of the next: 61 nodes that
    # would instance the leaves' mesh 10^6 times if the graph were followed as a DAG
    levels, width = 6, 10
    nodes: list[dict] = [{"children": list(range(1, 1 + width))}]
    for level in range(levels):
        first_next = 1 + (level + 1) * width
        for _ in range(width):
            nodes.append({"children": list(range(first_next, first_next + width))} if level < levels - 1 else {"mesh": 0})
    msg = refused(box_glb(nodes, [0]), UnreadableMeshError)
    assert "has two parents" in msg and "glTF nodes form a tree" in msg


def test_vertices_after_instancing_are_bounded():
    # 2,000 nodes (well under the node limit) instancing one 2,562-vertex sphere: a 130 kB file that
    # trimesh would expand to 5,124,000 vertices
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    nodes = [{"children": list(range(1, 2001))}] + [{"mesh": 0, "translation": [0.001 * i, 0, 0]} for i in range(2000)]
    data = glb(*mesh_doc(sphere, nodes, [0]))
    assert len(data) < 200_000
    msg = refused(data)
    assert f"GLB: {2000 * len(sphere.vertices):,} vertices after instancing, more than the limit of {MAX_GLTF_VERTICES:,}" in msg


def test_geometry_copies_after_instancing_are_bounded():
    # 6,000 nodes, each instancing a mesh of 2 primitives: 12,000 trimesh geometries
    nodes = [{"children": list(range(1, 6001))}] + [{"mesh": 0} for _ in range(6000)]
    msg = refused(box_glb(nodes, [0], primitives=2))
    assert f"12,000 mesh instances (node × primitive), more than the limit of {MAX_GLTF_INSTANCES:,}" in msg


def test_instancing_counts_every_scene_that_reaches_a_node():
    stats = check_gltf(box_glb([{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0}], [0]), "glb")
    assert (stats.nodes, stats.vertices, stats.instances, stats.triangles) == (3, 16, 2, 24)
    doc, binary = mesh_doc(trimesh.creation.box(), [{"mesh": 0}], [0])
    doc["scenes"] = [{"nodes": [0]}, {"nodes": [0]}, {"nodes": [0]}]
    assert check_gltf(glb(doc, binary), "glb").instances == 3


def test_bufferless_accessors_cannot_ask_for_gigabytes():
    # an accessor with no bufferView: trimesh would allocate `count` zeros (here 12 GB)
    doc, binary = mesh_doc(trimesh.creation.box(), [{"mesh": 0}], [0])
    doc["accessors"].append({"componentType": 5126, "count": 1_000_000_000, "type": "VEC3"})
    msg = refused(glb(doc, binary))
    assert "the accessors decode to more than" in msg and "accessors[2]" in msg


@pytest.mark.parametrize(
    "mutate,needle",
    [
        (lambda d: d["nodes"][0].update(children=[7]), "nodes[0].children[0] is 7, not an index in 0..1"),
        (lambda d: d["nodes"][0].update(children=[-1]), "nodes[0].children[0] is -1"),
        (lambda d: d["nodes"][0].update(children=[1, 1]), "node 1 is listed twice as a child of node 0"),
        (lambda d: d["nodes"][1].update(mesh=3), "nodes[1].mesh is 3"),
        (lambda d: d["scenes"][0].update(nodes=[1]), "node 1 is a root of scene 0 and also a child of node 0"),
        (lambda d: d.update(scene=2), "'scene' is 2"),
        (lambda d: d["meshes"][0]["primitives"][0]["attributes"].update(POSITION=9), "attributes.POSITION is 9"),
        (lambda d: d["accessors"][0].update(count="8"), "accessors[0].count is '8'"),
        (lambda d: d.update(nodes={"a": 1}), "'nodes' is not a list"),
    ],
    ids=[
        "child_out_of_range",
        "negative_child",
        "child_twice",
        "bad_mesh",
        "root_with_parent",
        "bad_scene",
        "bad_accessor",
        "count_type",
        "nodes_type",
    ],
)
def test_bad_indices_and_types_are_refused(mutate, needle):
    doc, binary = mesh_doc(trimesh.creation.box(), [{"children": [1]}, {"mesh": 0}], [0])
    check_gltf(glb(doc, binary), "glb")  # the unmodified file passes
    mutate(doc)
    assert needle in refused(glb(doc, binary), UnreadableMeshError)


def test_a_malformed_container_is_refused():
    good = box_glb([{"mesh": 0}], [0])
    assert "not a GLB file" in refused(b"GLTF" + good[4:], UnreadableMeshError)
    assert "version 1" in refused(good[:4] + struct.pack("<I", 1) + good[8:], UnreadableMeshError)
    assert "truncated" in refused(good[: len(good) - 8], UnreadableMeshError)
    assert "not JSON" in refused(good[:16] + struct.pack("<I", 0x004E4942) + good[20:], UnreadableMeshError)
    bad_json = b'{"nodes": [' + b" " * 3
    header = struct.pack("<4sII", b"glTF", 2, 20 + len(bad_json)) + struct.pack("<II", len(bad_json), 0x4E4F534A)
    assert "malformed JSON" in refused(header + bad_json, UnreadableMeshError)
    deep = b"[" * 100_000 + b"]" * 100_000
    header = struct.pack("<4sII", b"glTF", 2, 20 + len(deep)) + struct.pack("<II", len(deep), 0x4E4F534A)
    assert "GLB: " in refused(header + deep, UnreadableMeshError)


def test_gltf_json_is_checked_too():
    doc, binary = mesh_doc(trimesh.creation.box(), [{"mesh": 0, "children": [0]}], [0])
    doc["buffers"] = [{"byteLength": len(binary), "uri": "data:application/octet-stream;base64,"}]
    msg = refused(json.dumps(doc).encode(), file_type="gltf")
    assert msg.startswith("glTF: node 0 is its own child")


def test_a_normal_glb_still_loads():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.1))
    data = box.export(file_type="glb")
    stats = check_gltf(data, "glb")
    assert stats.instances == 1 and stats.vertices == len(box.vertices)
    obj = load_object(data, file_type="glb")
    assert obj.mass_properties.volume == pytest.approx(0.05 * 0.05 * 0.1, rel=1e-6)
    # and a scene that instances the box twice (a tree, within the limits) loads as two boxes
    two = load_object(box_glb([{"children": [1, 2]}, {"mesh": 0, "translation": [-0.1, 0, 0]}, {"mesh": 0}], [0]), file_type="glb")
    assert two.mass_properties.volume == pytest.approx(2 * 0.05**3, rel=1e-5)


def test_a_scene_trimesh_cannot_flatten_is_a_typed_error(monkeypatch):
    # whatever the pre-check misses, a failure of Scene.dump / concatenation is a MeshError, not a 500
    def boom(self, *a, **k):
        raise ValueError("Iteration limit exceeded!")

    monkeypatch.setattr(trimesh.Scene, "dump", boom)
    msg = refused(trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(file_type="glb"), UnreadableMeshError)
    assert "cannot be flattened" in msg and "Iteration limit exceeded" in msg


def test_a_gripper_part_glb_is_checked_before_trimesh_loads_it():
    cycle = box_glb([{"mesh": 0, "children": [1]}, {"mesh": 0, "children": [0]}], [0])
    text = boxes_yaml(left="{name: left_finger, body: left_finger, mesh: left.glb}")
    with pytest.raises(SpecError, match=r"parts\.left_finger\.mesh: GLB: node 0 is its own ancestor \(cycle\)"):
        gripper_from_upload(text.encode(), {"left.glb": cycle})


def test_the_glb_limits_are_named_constants():
    assert mesh_limits.MAX_GLTF_NODES < 200_000 and mesh_limits.MAX_GLTF_VERTICES == 5_000_000
    assert int.from_bytes(b"JSON", "little") == mesh_limits.GLB_CHUNK_JSON


# ----------------------------------------------------------------------------- gripper YAML


@pytest.mark.parametrize(
    "text",
    ["[" * 50_000 + "]" * 50_000, "{a: " * 50_000 + "1" + "}" * 50_000, "a:\n" + "- " * 50_000 + "x\n"],
    ids=["flow_sequence", "flow_mapping", "block_sequence"],
)
def test_deeply_nested_yaml_is_refused(text):
    t = time.perf_counter()
    with pytest.raises(SpecError, match=f"YAML nesting deeper than {MAX_YAML_DEPTH} levels"):
        gripper_from_text(text)
    print(f"refused in {time.perf_counter() - t:.4f} s")


def test_nesting_up_to_the_limit_parses_to_the_schema_check():
    # 32 levels is not a YAML error: the file then fails the schema, naming a field
    text = boxes_yaml(extra="description: " + "[" * (MAX_YAML_DEPTH - 1) + "]" * (MAX_YAML_DEPTH - 1))
    with pytest.raises(SpecError, match="gripper file: description: Input should be a valid string"):
        gripper_from_text(text)


def test_an_alias_bomb_is_refused():
    bomb = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for name, prev in zip("bcdefghi", "abcdefgh"):
        bomb += f"{name}: &{name} [{', '.join(['*' + prev] * 9)}]\n"
    with pytest.raises(SpecError, match=r"YAML anchors \(&a\) are not allowed"):
        gripper_from_text(bomb)
    with pytest.raises(SpecError, match=r"YAML aliases \(\*a\) are not allowed"):
        gripper_from_text(boxes_yaml(extra="description: *a"))


def test_an_integer_of_too_many_digits_is_a_spec_error():
    with pytest.raises(SpecError, match="a YAML value cannot be read"):
        gripper_from_text(boxes_yaml().replace("grasp_force: 70", "grasp_force: " + "9" * 5000))


# ----------------------------------------------------------------------------- gripper numbers


def _refused_gripper(text: str, field: str, reason: str) -> None:
    with pytest.raises(SpecError) as e:
        gripper_from_text(text)
    assert f"gripper file: {field}: " in str(e.value) and reason in str(e.value), str(e.value)


def test_the_test_gripper_file_is_valid():
    assert gripper_from_text(boxes_yaml()).max_grasp_force == 70.0  # the base of the cases below


@pytest.mark.parametrize("nan", [".nan", ".inf", "-.inf", "nan"])
def test_non_finite_coordinates_are_refused(nan):
    left = LEFT.replace("lo: [0.0399,", f"lo: [{nan},")
    _refused_gripper(boxes_yaml(left=left), "parts.1.box.lo.0", "finite number")


def test_an_overflowing_grasp_force_is_refused():
    _refused_gripper(boxes_yaml().replace("grasp_force: 70", "grasp_force: 1e400"), "grasp_force", "finite number")
    _refused_gripper(boxes_yaml().replace("grasp_force: 70", "grasp_force: 1.0e+400"), "grasp_force", "finite number")


def test_physical_bounds():
    base = boxes_yaml()
    _refused_gripper(base.replace("grasp_force: 70", "grasp_force: 20000"), "grasp_force", "less than or equal to 10000")
    _refused_gripper(base.replace("grasp_force: 70", "grasp_force: 0"), "grasp_force", "greater than 0")
    _refused_gripper(base.replace("hand: 0.73", "hand: 0"), "masses.hand", "greater than 0")
    _refused_gripper(base.replace("finger: 0.015", "finger: 0"), "masses.finger", "greater than 0")
    _refused_gripper(base.replace("finger: 0.015", "finger: 500"), "masses.finger", "less than or equal to 100")
    _refused_gripper(base + "closing_speed: 50\n", "closing_speed", "less than or equal to 10")
    _refused_gripper(base + "closing_speed: -1\n", "closing_speed", "greater than 0")
    _refused_gripper(base + "scale: 5000\n", "scale", "less than or equal to 1000")
    _refused_gripper(base.replace("max_opening: 0.0798", "max_opening: -0.0798"), "max_opening", "greater than 0")
    _refused_gripper(base + "frame: {approach: [0, 0, 1e300]}\n", "frame.approach.2", "less than or equal to")


def test_a_two_metre_part_is_refused_naming_the_coordinate():
    palm = PALM.replace("hi: [0.1040,", "hi: [2.0,")
    _refused_gripper(boxes_yaml().replace(PALM, palm), "parts.0.box.hi.0", "is 2 m, not under the limit of 1 m")


def test_lengths_are_checked_after_scale():
    # the same file with scale 10: the tcp (0.1034 file units) lies 1.034 m out
    _refused_gripper(boxes_yaml() + "scale: 10\n", "tcp.2", "0.1034 file units × scale 10 is 1.034 m")
    _refused_gripper(boxes_yaml().replace("travel: 0.0399", "travel: 1.5"), "kinematics.travel", "is 1.5 m, not under the limit of 1 m")
    _refused_gripper(boxes_yaml(max_opening=1.2), "max_opening", "is 1.2 m")
    vertices = "[" + ", ".join(f"[{x}, {y}, {z}]" for x in (0.04, 0.07) for y in (-0.01, 0.01) for z in (0.06, 3.0)) + "]"
    left = f"{{name: left_finger, body: left_finger, vertices: {vertices}}}"
    _refused_gripper(boxes_yaml(left=left), "parts.1.vertices.1.2", "is 3 m")


def test_a_part_mesh_beyond_a_metre_is_refused():
    big = trimesh.creation.box(bounds=[[0.0399, -0.0105, 0.0585], [1.5, 0.0105, 0.1122]]).export(file_type="stl")
    text = boxes_yaml(left="{name: left_finger, body: left_finger, mesh: left.stl}")
    with pytest.raises(SpecError, match=r"parts\.left_finger\.mesh: a vertex 1\.5 m from zero"):
        gripper_from_upload(text.encode(), {"left.stl": big})


def test_the_built_in_grippers_still_load():
    for name in builtin_names():
        desc = builtin_gripper(name)
        assert desc.name == name and 0 < desc.max_opening < 1 and 0 < desc.max_grasp_force <= 10_000


def test_the_glb_builder_writes_what_trimesh_reads():
    # keep the GLB builders honest: trimesh reads what glb() writes
    scene = trimesh.load(io.BytesIO(box_glb([{"mesh": 0}], [0])), file_type="glb")
    assert isinstance(scene, trimesh.Scene) and len(scene.geometry) == 1


def test_a_flat_yaml_of_a_million_values_is_refused_before_it_is_built():
    """A few MB of inline numbers held a worker thread for a minute in yaml.safe_load; now the event scan stops it."""
    from graspgrid.grippers import MAX_YAML_EVENTS, gripper_from_text

    text = "format: graspgrid-gripper/1\nname: flat\nparts:\n" + "".join(f"- [{i}, {i}, {i}]\n" for i in range(120_000))
    assert len(text) < 4_000_000  # under the file size limit: the event cap is what refuses it
    t0 = time.perf_counter()
    with pytest.raises(SpecError, match="YAML values"):
        gripper_from_text(text)
    print(f"\n{MAX_YAML_EVENTS:,}-event cap: refused in {time.perf_counter() - t0:.2f} s")
