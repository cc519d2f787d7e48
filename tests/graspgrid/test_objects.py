"""Object loading: formats, vertex merging, repair, size sanity, mass properties, ids, and clear errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspgrid.errors import (
    AbsurdSizeError,
    DegenerateMeshError,
    EmptyMeshError,
    MeshError,
    NonClosedMeshError,
    UnreadableMeshError,
)
from graspgrid.objects.catalog import resolve_object
from graspgrid.objects.mesh import load_object


def _export(mesh: trimesh.Trimesh, fmt: str) -> bytes:
    data = mesh.export(file_type=fmt)
    return data.encode() if isinstance(data, str) else data


@pytest.fixture
def box():
    return trimesh.creation.box(extents=(0.05, 0.05, 0.1))


@pytest.mark.parametrize("fmt", ["obj", "stl", "ply", "glb", "off"])
def test_formats_load_to_the_same_solid_and_id(box, fmt, tmp_path):
    path = tmp_path / f"box.{fmt}"
    data = _export(box, fmt)
    path.write_bytes(data)
    obj = load_object(path)
    assert obj.mesh.is_watertight and obj.mesh.is_winding_consistent
    # some formats store float32 coordinates: equal to ~1e-8 m
    assert obj.mass_properties.volume == pytest.approx(0.05 * 0.05 * 0.1, rel=1e-6)
    assert obj.name == "box"
    ref = load_object(_export(box, "ply"), file_type="ply")
    np.testing.assert_allclose(np.sort(obj.mesh.vertices, axis=0), np.sort(ref.mesh.vertices, axis=0), atol=1e-7)


def test_constant_density_mass_properties(box):
    obj = load_object(_export(box, "ply"), file_type="ply", density=1000.0)
    mp = obj.mass_properties
    assert mp.mass == pytest.approx(1000 * 0.05 * 0.05 * 0.1)
    np.testing.assert_allclose(mp.center_of_mass, [0, 0, 0], atol=1e-12)
    # solid box inertia about the COM: m/12 (b^2 + c^2)
    m = mp.mass
    np.testing.assert_allclose(np.diag(mp.inertia), [m / 12 * (0.05**2 + 0.1**2)] * 2 + [m / 12 * 2 * 0.05**2], rtol=1e-6)


def test_uv_seam_duplicates_are_merged_to_a_closed_solid(box):
    # Split every vertex per face, as an OBJ with UV seams does: the raw mesh is open.
    v = box.vertices[box.faces].reshape(-1, 3)
    f = np.arange(len(v)).reshape(-1, 3)
    raw = trimesh.Trimesh(v, f, process=False)
    assert not raw.is_watertight
    obj = load_object(_export(raw, "obj"), file_type="obj")
    assert obj.mesh.is_watertight and len(obj.mesh.vertices) == 8
    assert not obj.repaired


def test_reversed_winding_is_fixed(box):
    inv = box.copy()
    inv.invert()
    obj = load_object(_export(inv, "ply"), file_type="ply")
    assert obj.mesh.volume > 0


def test_zero_volume_fin_is_removed(box):
    # a duplicated triangle with opposite winding (a "fin") makes three edges non-manifold
    f = np.vstack([box.faces, box.faces[:1], box.faces[:1, ::-1]])
    fin = trimesh.Trimesh(box.vertices, f, process=False)
    obj = load_object(_export(fin, "ply"), file_type="ply")
    # the face now stands three times (original, copy, reversed copy): one copy is kept, the fin pair dropped
    assert obj.mesh.is_watertight and len(obj.mesh.faces) == len(box.faces)
    assert obj.mass_properties.volume == pytest.approx(box.volume, rel=1e-6)


def test_open_mesh_is_repaired_or_rejected(box):
    # a box with one face missing: open, manifold3d cannot close a hole
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)
    with pytest.raises(NonClosedMeshError, match=r"not a closed solid|not closed"):
        load_object(_export(open_box, "ply"), file_type="ply")


def test_object_id_is_a_content_hash(box):
    a = load_object(_export(box, "ply"), file_type="ply")
    b = load_object(_export(box, "ply"), file_type="ply")
    c = load_object(_export(trimesh.creation.box(extents=(0.05, 0.05, 0.11)), "ply"), file_type="ply")
    assert a.object_id == b.object_id != c.object_id
    assert len(a.object_id) == 16 and int(a.object_id, 16) >= 0
    # processed geometry round-trips through PLY with the same id
    assert load_object(a.to_ply_bytes(), file_type="ply").object_id == a.object_id


@pytest.mark.ycb
@pytest.mark.parametrize("name", ["025_mug", "004_sugar_box", "011_banana", "037_scissors", "035_power_drill"])
def test_ycb_objects_round_trip_through_the_store_format(ycb_object, name):
    """Workers reload objects from to_ply_bytes(): the vertices must come back bit for bit (same id)."""
    obj = ycb_object(name)
    again = load_object(obj.to_ply_bytes(), file_type="ply", name=name)
    assert again.object_id == obj.object_id
    assert np.array_equal(again.mesh.vertices, obj.mesh.vertices) and np.array_equal(again.mesh.faces, obj.mesh.faces)


def test_size_sanity_and_explicit_scale(box):
    mm = box.copy()
    mm.apply_scale(1000.0)  # a 50 x 50 x 100 "mm" box read as metres: 100 m
    with pytest.raises(AbsurdSizeError, match=r"larger than 1 m|more than 1"):
        load_object(_export(mm, "stl"), file_type="stl")
    obj = load_object(_export(mm, "stl"), file_type="stl", scale=0.001)
    assert np.max(obj.extents) == pytest.approx(0.1)
    tiny = trimesh.creation.box(extents=(0.001, 0.001, 0.002))
    with pytest.raises(AbsurdSizeError, match="less than"):
        load_object(_export(tiny, "stl"), file_type="stl")
    with pytest.raises(AbsurdSizeError, match="scale"):
        load_object(_export(box, "stl"), file_type="stl", scale=-1.0)


def test_two_metre_object_is_rejected(tmp_path):
    p = tmp_path / "big.stl"
    p.write_bytes(_export(trimesh.creation.box(extents=(2.0, 0.5, 0.5)), "stl"))
    with pytest.raises(AbsurdSizeError, match="2 m"):
        load_object(p)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.obj"
    p.write_bytes(b"")
    with pytest.raises(EmptyMeshError, match="empty"):
        load_object(p)


def test_file_without_triangles(tmp_path):
    p = tmp_path / "points.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(EmptyMeshError, match="no triangles"):
        load_object(p)


@pytest.mark.parametrize(
    "name,content",
    [("notamesh.stl", b"\x00\x01garbage" * 10), ("notes.ply", b"hello world, not a ply"), ("model.glb", b"GLTF????")],
)
def test_non_mesh_files(tmp_path, name, content):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises((UnreadableMeshError, EmptyMeshError)):
        load_object(p)


def test_unsupported_extension_and_missing_file(tmp_path):
    p = tmp_path / "mesh.txt"
    p.write_text("hello")
    with pytest.raises(UnreadableMeshError, match="unsupported mesh format"):
        load_object(p)
    with pytest.raises(UnreadableMeshError, match="no such file"):
        load_object(tmp_path / "nope.obj")


def test_flat_mesh_is_degenerate():
    plane = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2], [2, 1, 0], [2, 3, 1]])
    with pytest.raises(DegenerateMeshError, match="no volume"):
        load_object(_export(plane, "ply"), file_type="ply")
    one_sided = trimesh.Trimesh(plane.vertices, plane.faces[:2], process=False)
    with pytest.raises(DegenerateMeshError, match="flat"):
        load_object(_export(one_sided, "ply"), file_type="ply")


def test_fully_enclosed_inner_shell_is_rejected():
    outer = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    inner = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    nested = trimesh.util.concatenate([outer, inner])
    with pytest.raises(DegenerateMeshError, match="enclosed"):
        load_object(_export(nested, "ply"), file_type="ply")
    # two separate bodies side by side are fine
    apart = trimesh.util.concatenate([outer, inner.copy().apply_translation([0.2, 0, 0])])
    assert load_object(_export(apart, "ply"), file_type="ply").mesh.body_count == 2


def test_non_finite_vertices(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    with pytest.raises(MeshError):
        load_object(p)


def test_builtin_box_reference():
    obj = resolve_object("builtin:box")
    np.testing.assert_allclose(obj.extents, [0.05, 0.05, 0.1])
    with pytest.raises(UnreadableMeshError, match="unknown built-in"):
        resolve_object("builtin:sphere")


@pytest.mark.parametrize("name", ["025_mug", "037_scissors", "005_tomato_soup_can", "024_bowl"])
def test_ycb_meshes_load_as_closed_solids(ycb_path, name):
    obj = load_object(ycb_path(name))
    assert obj.mesh.is_watertight and obj.mesh.is_winding_consistent and obj.mesh.volume > 0
    assert obj.name == name
    assert 0.01 < np.max(obj.extents) < 0.3
