"""Grasp objects: load, repair and validate a mesh into a closed solid of constant density.

Everything downstream (the grid bound, the collision filter, the MuJoCo model)
assumes the object is a closed, consistently wound, positive-volume solid in
metres. :func:`load_object` either delivers that or raises a typed
:class:`~graspgrid.errors.MeshError` whose message names the problem.

Object ids are content hashes of the *processed* geometry (vertices and faces after
merging and repair, after scaling), so the same solid gets the same id whatever
file format or vertex order it came in with, and a different repair gives a
different id.
"""

from __future__ import annotations

import hashlib
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from graspgrid.errors import (
    AbsurdSizeError,
    DegenerateMeshError,
    EmptyMeshError,
    NonClosedMeshError,
    UnreadableMeshError,
)
from graspgrid.objects.limits import check_gltf

SUPPORTED_FORMATS = ("obj", "stl", "ply", "glb", "gltf", "off")
MAX_EXTENT_M = 1.0  # larger than this without an explicit scale: probably millimetres
MIN_EXTENT_M = 0.005  # smaller than this without an explicit scale: probably a unit slip
DEFAULT_DENSITY = 150.0  # kg/m^3, ACRONYM's constant object density
_MERGE_DIGITS = 8  # vertices closer than 1e-8 m are one vertex (UV seams duplicate them)


@dataclass(frozen=True)
class MassProperties:
    """Constant-density rigid-body properties, in the object frame.

    mass [kg], center_of_mass (3,) [m], inertia (3,3) [kg m^2] about the centre of mass.
    """

    density: float
    volume: float
    mass: float
    center_of_mass: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class GraspObject:
    """A closed solid object to grasp. Geometry in metres, in the object's own frame."""

    object_id: str
    name: str
    mesh: trimesh.Trimesh
    mass_properties: MassProperties
    repaired: bool  # True when manifold3d had to rebuild the surface

    @property
    def bounds(self) -> np.ndarray:
        """(2,3) axis-aligned bounds [m] in the object frame."""
        return np.asarray(self.mesh.bounds, dtype=np.float64)

    @property
    def extents(self) -> np.ndarray:
        return self.bounds[1] - self.bounds[0]

    def to_ply_bytes(self) -> bytes:
        """The processed geometry as binary PLY with float64 vertices; reloading it gives the same object id.

        (trimesh's PLY writer stores float32 vertices, which moves them by up to ~4 nm and so
        changes the content-hash id: workers would reload a different object.)
        """
        return ply_float64(self.mesh.vertices, self.mesh.faces)


def ply_float64(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary little-endian PLY of a triangle mesh: vertices as doubles (exact), faces as int32 index lists."""
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.asarray(faces, dtype=np.int64)
    if f.size and (f.min() < 0 or f.max() >= len(v) or f.max() >= 2**31):
        raise ValueError("face indices out of range")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    rec = np.empty(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    rec["n"] = 3
    rec["idx"] = f
    return header + v.tobytes() + rec.tobytes()


def geometry_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """16-hex-digit sha256 of float64 vertices and int64 faces, little-endian."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return h.hexdigest()[:16]


def load_object(
    source: str | os.PathLike | bytes,
    *,
    file_type: str | None = None,
    scale: float | None = None,
    density: float = DEFAULT_DENSITY,
    name: str | None = None,
) -> GraspObject:
    """Load a mesh file (OBJ/STL/PLY/GLB/OFF) into a validated :class:`GraspObject`.

    Parameters
    ----------
    source : path to a mesh file, or its raw bytes (then ``file_type`` is required).
    file_type : format, e.g. ``"obj"``; defaults to the path's extension.
    scale : multiply vertex coordinates by this to get metres (e.g. 0.001 for mm).
        When given, the 5 mm–1 m size check is skipped: you have stated the units.
    density : constant density [kg/m^3] for the mass properties.
    name : a human-readable name; defaults to the file's parent folder or stem.

    Raises
    ------
    UnreadableMeshError, EmptyMeshError, DegenerateMeshError, NonClosedMeshError, AbsurdSizeError;
    MeshError for a GLB/glTF whose scene graph expands past :mod:`graspgrid.objects.limits`' limits
    """
    data, file_type, default_name = _read_source(source, file_type)
    if not density > 0 or not np.isfinite(density):
        raise DegenerateMeshError(f"density must be a positive number of kg/m^3, got {density!r}")
    mesh = _parse(data, file_type)
    if scale is not None:
        if not (np.isfinite(scale) and scale > 0):
            raise AbsurdSizeError(f"scale must be a positive finite number, got {scale!r}")
        mesh.apply_scale(float(scale))
    else:
        _check_size(mesh)
    mesh, repaired = _to_closed_solid(mesh)
    _check_no_nested_shells(mesh)

    mesh.density = float(density)
    com = mesh.center_mass
    mp = MassProperties(
        density=float(density),
        volume=float(mesh.volume),
        mass=float(mesh.mass),
        center_of_mass=(float(com[0]), float(com[1]), float(com[2])),
        inertia=tuple((float(r[0]), float(r[1]), float(r[2])) for r in mesh.moment_inertia),
    )
    oid = geometry_hash(mesh.vertices, mesh.faces)
    return GraspObject(object_id=oid, name=name or default_name, mesh=mesh, mass_properties=mp, repaired=repaired)


# ------------------------------------------------------------------------- helpers


def _read_source(source: str | os.PathLike | bytes, file_type: str | None) -> tuple[bytes, str, str]:
    if isinstance(source, (bytes, bytearray, memoryview)):
        if not file_type:
            raise UnreadableMeshError("file_type is required when loading a mesh from bytes")
        data, default_name = bytes(source), "object"
    else:
        path = Path(source)
        if not path.is_file():
            raise UnreadableMeshError(f"{path}: no such file")
        try:
            data = path.read_bytes()
        except OSError as e:
            raise UnreadableMeshError(f"{path}: cannot read ({e})") from e
        file_type = file_type or path.suffix.lstrip(".")
        # YCB-style layouts keep every object in its own folder as textured.obj
        default_name = path.parent.name if path.stem in ("textured", "model", "nontextured") else path.stem
    file_type = (file_type or "").lower().lstrip(".")
    if file_type not in SUPPORTED_FORMATS:
        raise UnreadableMeshError(f"unsupported mesh format {file_type!r}; supported: {', '.join(SUPPORTED_FORMATS)}")
    if len(data) == 0:
        raise EmptyMeshError("the mesh file is empty (0 bytes)")
    return data, file_type, default_name


def _parse(data: bytes, file_type: str) -> trimesh.Trimesh:
    if file_type in ("glb", "gltf"):
        check_gltf(data, file_type)  # bound what the scene graph expands to before trimesh builds it
    try:
        loaded: trimesh.parent.Geometry | None = trimesh.load(io.BytesIO(data), file_type=file_type, process=False, skip_materials=True)
    except Exception as e:  # trimesh raises many types for garbage input
        raise UnreadableMeshError(f"not a readable {file_type.upper()} mesh: {type(e).__name__}: {e}") from e
    if isinstance(loaded, trimesh.Scene):
        try:
            geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
            loaded = trimesh.util.concatenate(geoms) if geoms else None
        except Exception as e:  # a scene graph trimesh cannot flatten (e.g. "Iteration limit exceeded")
            raise UnreadableMeshError(f"the {file_type.upper()} scene cannot be flattened into one mesh: {type(e).__name__}: {e}") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0 or len(loaded.vertices) == 0:
        raise EmptyMeshError(f"the {file_type.upper()} file holds no triangles")
    v = np.asarray(loaded.vertices, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise UnreadableMeshError("the mesh has non-finite (NaN/inf) vertex coordinates")
    # Merge by position only: UV seams and per-face normals duplicate vertices.
    mesh = trimesh.Trimesh(vertices=v, faces=np.asarray(loaded.faces), process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True, digits_vertex=_MERGE_DIGITS)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
    mesh.update_faces(_drop_fins(mesh.faces))
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise DegenerateMeshError("the mesh encloses no volume: every triangle is degenerate (zero area) or a duplicated zero-volume fin")
    return mesh


def _drop_fins(faces: np.ndarray) -> np.ndarray:
    """(F,) bool mask keeping faces that are not duplicated on the same vertex triple.

    Exporters sometimes leave a zero-volume "fin": the same triangle twice, once per
    winding. Dropping one copy leaves a non-manifold edge; dropping both closes it.
    An odd number of copies keeps one.
    """
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    keep = counts[inverse] == 1
    for group in np.flatnonzero(counts > 1):
        members = np.flatnonzero(inverse == group)
        if len(members) % 2 == 1:
            keep[members[0]] = True
    return keep


def _check_size(mesh: trimesh.Trimesh) -> None:
    ext = float(np.max(mesh.extents))
    if ext > MAX_EXTENT_M:
        raise AbsurdSizeError(
            f"object is {ext:.3g} m across (largest extent), more than {MAX_EXTENT_M} m: "
            "is the mesh in millimetres? pass a scale (e.g. scale=0.001) to state the units"
        )
    if ext < MIN_EXTENT_M:
        raise AbsurdSizeError(
            f"object is {ext:.3g} m across (largest extent), less than {MIN_EXTENT_M} m: "
            "pass a scale to state the units if this is intended"
        )


def _to_closed_solid(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, bool]:
    """Return a watertight, consistently wound, outward-facing copy, repairing with manifold3d if needed."""
    if float(np.min(mesh.extents)) <= 1e-9 or _rank(mesh.vertices) < 3:
        raise DegenerateMeshError("the mesh is flat (all vertices on a plane or line): it encloses no volume")
    repaired = False
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        mesh = _manifold_repair(mesh)
        repaired = True
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.volume > 1e-15:
        raise DegenerateMeshError(f"the mesh encloses no volume (volume {mesh.volume:.3g} m^3)")
    return mesh, repaired


def _rank(v: np.ndarray) -> int:
    c = v - v.mean(axis=0)
    s = np.linalg.svd(c[:: max(1, len(c) // 5000)], compute_uv=False)
    return int(np.sum(s > 1e-9 * max(s[0], 1e-300)))


def _manifold_repair(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    import manifold3d

    try:
        m = manifold3d.Manifold(
            manifold3d.Mesh(
                vert_properties=np.asarray(mesh.vertices, dtype=np.float32),
                tri_verts=np.asarray(mesh.faces, dtype=np.uint32),
            )
        )
    except Exception as e:
        raise NonClosedMeshError(f"the surface is not closed and manifold3d cannot repair it: {e}") from e
    status = m.status()
    if status != manifold3d.Error.NoError or m.is_empty():
        boundary = _open_edge_count(mesh)
        raise NonClosedMeshError(
            f"the surface is not a closed solid ({boundary} open or non-manifold edges) and cannot be repaired (manifold3d: {status.name})"
        )
    out = m.to_mesh()
    # manifold3d works in float32; the repaired geometry is that float32 geometry.
    fixed = trimesh.Trimesh(
        vertices=np.asarray(out.vert_properties[:, :3], dtype=np.float64),
        faces=np.asarray(out.tri_verts, dtype=np.int64),
        process=True,
    )
    if not (fixed.is_watertight and fixed.is_winding_consistent):
        raise NonClosedMeshError("manifold3d repair did not produce a closed surface")
    return fixed


def _open_edge_count(mesh: trimesh.Trimesh) -> int:
    edges = mesh.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int(np.sum(counts != 2))


def _check_no_nested_shells(mesh: trimesh.Trimesh) -> None:
    """Reject a body that lies wholly inside another body (a hidden inner shell).

    Such a mesh is ambiguous: a cavity if wound inwards (manifold3d would have kept
    it as a hollow), or a duplicated solid if wound outwards. Either way the
    solid it describes is not what a grasp simulator can model as one rigid body
    of constant density.
    """
    bodies = mesh.split(only_watertight=False)
    if len(bodies) < 2:
        return
    for i, inner in enumerate(bodies):
        probe = inner.vertices[:1]
        for j, outer in enumerate(bodies):
            if i != j and _contains_any(outer, probe):
                raise DegenerateMeshError(
                    f"the mesh has {len(bodies)} shells and shell {i} lies fully enclosed in shell {j}: "
                    "nested (hollow) shells are not supported; export the outer surface only"
                )


def _contains_any(mesh: trimesh.Trimesh, points: np.ndarray) -> bool:
    lo, hi = mesh.bounds
    if not np.all((points >= lo) & (points <= hi)):
        return False
    return bool(np.any(mesh.contains(points)))
