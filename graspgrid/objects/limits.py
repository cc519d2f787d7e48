"""Bounds on what a glTF / GLB mesh upload expands to, checked before trimesh loads it.

A GLB file's size says little about the work it asks for. Its JSON scene graph may
instance one small mesh from thousands of nodes (trimesh's ``Scene.dump`` copies the
mesh once per node: a 9 MB file with 200,000 nodes instancing one box took minutes and
gigabytes), declare accessors with no buffer behind them (trimesh allocates
``count`` zeros for each), or link its nodes into a cycle (``Scene.dump`` raises
"Iteration limit exceeded" after walking it). None of that shows in the byte count,
so a limit on the request body cannot catch it.

:func:`check_gltf` reads only the container and its JSON, in time linear in the JSON,
and bounds what loading it would produce: the number of nodes, a node graph that is a
forest (no cycles, no node with two parents), the vertices, triangles and geometry
copies *after* instancing (every node reachable from a scene, times the number of times
it is instanced), and the bytes that the accessors decode to. A file that breaks one of
these raises a :class:`~graspgrid.errors.MeshError` naming the reason, before the
expensive step, instead of a timeout, an out-of-memory kill or an HTTP 500.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

from graspgrid.errors import MeshError, UnreadableMeshError

GLB_MAGIC = b"glTF"
GLB_VERSION = 2
GLB_HEADER_BYTES = 12  # magic, version, total length (little-endian uint32 each)
GLB_CHUNK_HEADER_BYTES = 8  # chunk length, chunk type
GLB_CHUNK_JSON = 0x4E4F534A  # b"JSON" read as a little-endian uint32

MAX_GLB_JSON_BYTES = 16 * 1024 * 1024  # the JSON chunk is the scene description; geometry lives in the BIN chunk
MAX_GLTF_NODES = 10_000  # a grasp object is one rigid body; ~2 s of trimesh work at this many instancing nodes
MAX_GLTF_VERTICES = 5_000_000  # after instancing (and stored, before it); ~120 MB of float64 vertices
MAX_GLTF_TRIANGLES = 10_000_000  # after instancing: a closed surface has ~2 triangles per vertex
MAX_GLTF_INSTANCES = 10_000  # geometry copies after instancing (one trimesh object each), and stored primitives
MAX_GLTF_ACCESSOR_BYTES = 256 * 1024 * 1024  # all accessors decoded (a bufferless accessor is `count` zeros)

_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_TRIANGLES, _TRIANGLE_STRIP, _TRIANGLE_FAN = 4, 5, 6


@dataclass(frozen=True)
class GltfStats:
    """What loading a checked glTF produces: counts after instancing, over every scene."""

    nodes: int
    vertices: int  # sum of POSITION counts over every instanced primitive
    triangles: int
    instances: int  # primitive copies (one trimesh geometry each)
    accessor_bytes: int


def check_gltf(data: bytes, file_type: str) -> GltfStats:
    """Check a GLB (``file_type`` "glb") or glTF JSON ("gltf") file against the limits above.

    Raises UnreadableMeshError for a malformed container or JSON, bad indices, a cycle or a
    node with two parents, and MeshError for a file over a limit; the message starts with
    "GLB:" or "glTF:" and names the reason.
    """
    if file_type == "glb":
        return check_gltf_json(_glb_json(data), "GLB")
    return check_gltf_json(_parse_json(data, "glTF"), "glTF")


def _glb_json(data: bytes) -> Any:
    """The parsed JSON chunk of a GLB container, after checking its header."""
    head = GLB_HEADER_BYTES + GLB_CHUNK_HEADER_BYTES
    if len(data) < head:
        raise UnreadableMeshError(f"GLB: {len(data)} bytes, too short for a GLB header ({head} bytes)")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC:
        raise UnreadableMeshError(f"GLB: not a GLB file (magic {magic!r}, expected {GLB_MAGIC!r})")
    if version != GLB_VERSION:
        raise UnreadableMeshError(f"GLB: version {version}, only glTF {GLB_VERSION} is supported")
    if length > len(data):
        raise UnreadableMeshError(f"GLB: the header says {length:,} bytes, the file has {len(data):,} (truncated?)")
    chunk_length, chunk_type = struct.unpack_from("<II", data, GLB_HEADER_BYTES)
    if chunk_type != GLB_CHUNK_JSON:
        raise UnreadableMeshError(f"GLB: the first chunk is of type 0x{chunk_type:08X}, not JSON (0x{GLB_CHUNK_JSON:08X})")
    if chunk_length > MAX_GLB_JSON_BYTES:
        raise MeshError(f"GLB: a JSON chunk of {chunk_length:,} bytes, more than the limit of {MAX_GLB_JSON_BYTES:,}")
    if head + chunk_length > len(data):
        raise UnreadableMeshError(f"GLB: the JSON chunk ({chunk_length:,} bytes) runs past the end of the file")
    return _parse_json(data[head : head + chunk_length], "GLB")


def _parse_json(text: bytes, label: str) -> Any:
    try:
        return json.loads(text)
    except RecursionError:
        raise UnreadableMeshError(f"{label}: the JSON is nested too deeply") from None
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError, or an integer of too many digits
        raise UnreadableMeshError(f"{label}: malformed JSON ({e})") from None


def _index(value: object, size: int, where: str, label: str) -> int:
    """``value`` as an index into a list of ``size`` items (no bools, no negative indices)."""
    if type(value) is not int or not 0 <= value < size:
        raise UnreadableMeshError(f"{label}: {where} is {value!r}, not an index in 0..{size - 1}")
    return value


def _list(doc: dict, key: str, label: str) -> list:
    value = doc.get(key, [])
    if not isinstance(value, list):
        raise UnreadableMeshError(f"{label}: '{key}' is not a list")
    return value


def _dict(value: object, where: str, label: str) -> dict:
    if not isinstance(value, dict):
        raise UnreadableMeshError(f"{label}: {where} is not a JSON object")
    return value


def check_gltf_json(doc: Any, label: str = "glTF") -> GltfStats:
    """Check a parsed glTF 2.0 JSON document (see :func:`check_gltf`); ``label`` prefixes messages."""
    doc = _dict(doc, "the top level", label)
    nodes = _list(doc, "nodes", label)
    if len(nodes) > MAX_GLTF_NODES:
        raise MeshError(f"{label}: {len(nodes):,} nodes, more than the limit of {MAX_GLTF_NODES:,}")
    accessors = _list(doc, "accessors", label)
    meshes = _list(doc, "meshes", label)
    scenes = _list(doc, "scenes", label)

    # accessors: what they decode to
    counts: list[int] = []
    accessor_bytes = 0
    for i, a in enumerate(accessors):
        a = _dict(a, f"accessors[{i}]", label)
        count, ctype, atype = a.get("count"), a.get("componentType"), a.get("type")
        if type(count) is not int or count < 0:
            raise UnreadableMeshError(f"{label}: accessors[{i}].count is {count!r}, not a non-negative integer")
        if ctype not in _COMPONENT_BYTES or atype not in _TYPE_COMPONENTS:
            raise UnreadableMeshError(f"{label}: accessors[{i}] has an unknown componentType {ctype!r} or type {atype!r}")
        counts.append(count)
        accessor_bytes += count * _COMPONENT_BYTES[ctype] * _TYPE_COMPONENTS[atype]
        if accessor_bytes > MAX_GLTF_ACCESSOR_BYTES:
            raise MeshError(f"{label}: the accessors decode to more than {MAX_GLTF_ACCESSOR_BYTES:,} bytes (the limit) by accessors[{i}]")

    # meshes: vertices, triangles and primitives of one copy of each
    mesh_cost: list[tuple[int, int, int]] = []
    stored_vertices = stored_primitives = 0
    for m, mesh in enumerate(meshes):
        prims = _list(_dict(mesh, f"meshes[{m}]", label), "primitives", label)
        verts = tris = 0
        for p, prim in enumerate(prims):
            where = f"meshes[{m}].primitives[{p}]"
            prim = _dict(prim, where, label)
            attributes = _dict(prim.get("attributes", {}), f"{where}.attributes", label)
            n = 0
            if "POSITION" in attributes:
                n = counts[_index(attributes["POSITION"], len(accessors), f"{where}.attributes.POSITION", label)]
            n_idx = n  # a primitive without indices draws its vertices in order
            if "indices" in prim:
                n_idx = counts[_index(prim["indices"], len(accessors), f"{where}.indices", label)]
            mode = prim.get("mode", _TRIANGLES)
            if mode == _TRIANGLES:
                tris += n_idx // 3
            elif mode in (_TRIANGLE_STRIP, _TRIANGLE_FAN):
                tris += max(n_idx - 2, 0)
            verts += n
        mesh_cost.append((verts, tris, len(prims)))
        stored_vertices += verts
        stored_primitives += len(prims)
    if stored_vertices > MAX_GLTF_VERTICES:
        raise MeshError(f"{label}: the meshes hold {stored_vertices:,} vertices, more than the limit of {MAX_GLTF_VERTICES:,}")
    if stored_primitives > MAX_GLTF_INSTANCES:
        raise MeshError(f"{label}: {stored_primitives:,} mesh primitives, more than the limit of {MAX_GLTF_INSTANCES:,}")

    # the node graph: a forest (each node has at most one parent, no cycles)
    parent = [-1] * len(nodes)
    children: list[list[int]] = []
    node_mesh: list[int] = []
    for i, node in enumerate(nodes):
        node = _dict(node, f"nodes[{i}]", label)
        node_mesh.append(_index(node["mesh"], len(meshes), f"nodes[{i}].mesh", label) if "mesh" in node else -1)
        kids = [_index(c, len(nodes), f"nodes[{i}].children[{j}]", label) for j, c in enumerate(_list(node, "children", label))]
        for c in kids:
            if c == i:
                raise UnreadableMeshError(f"{label}: node {i} is its own child (cycle)")
            if parent[c] == i:
                raise UnreadableMeshError(f"{label}: node {c} is listed twice as a child of node {i}")
            if parent[c] != -1:
                raise UnreadableMeshError(f"{label}: node {c} has two parents (nodes {parent[c]} and {i}); glTF nodes form a tree")
            parent[c] = i
        children.append(kids)
    order = _top_down(parent, children)
    if len(order) < len(nodes):
        raise UnreadableMeshError(f"{label}: node {_on_cycle(parent, set(order))} is its own ancestor (cycle)")

    # instancing: how many times each node is reached from the scenes' roots
    if "scene" in doc:
        _index(doc["scene"], len(scenes), "'scene'", label)
    times = [0] * len(nodes)
    for s, scene in enumerate(scenes):
        roots = _list(_dict(scene, f"scenes[{s}]", label), "nodes", label)
        seen: set[int] = set()
        for j, r in enumerate(roots):
            r = _index(r, len(nodes), f"scenes[{s}].nodes[{j}]", label)
            if r in seen:
                raise UnreadableMeshError(f"{label}: node {r} is listed twice as a root of scene {s}")
            if parent[r] != -1:
                raise UnreadableMeshError(f"{label}: node {r} is a root of scene {s} and also a child of node {parent[r]}")
            seen.add(r)
            times[r] += 1
    vertices = triangles = instances = 0
    for i in order:
        if parent[i] != -1:
            times[i] = times[parent[i]]
        if times[i] and node_mesh[i] >= 0:
            v, t, p = mesh_cost[node_mesh[i]]
            vertices, triangles, instances = vertices + times[i] * v, triangles + times[i] * t, instances + times[i] * p
    if vertices > MAX_GLTF_VERTICES:
        raise MeshError(f"{label}: {vertices:,} vertices after instancing, more than the limit of {MAX_GLTF_VERTICES:,}")
    if triangles > MAX_GLTF_TRIANGLES:
        raise MeshError(f"{label}: {triangles:,} triangles after instancing, more than the limit of {MAX_GLTF_TRIANGLES:,}")
    if instances > MAX_GLTF_INSTANCES:
        raise MeshError(f"{label}: {instances:,} mesh instances (node × primitive), more than the limit of {MAX_GLTF_INSTANCES:,}")
    return GltfStats(nodes=len(nodes), vertices=vertices, triangles=triangles, instances=instances, accessor_bytes=accessor_bytes)


def _on_cycle(parent: list[int], reached: set[int]) -> int:
    """A node on a cycle, given the nodes ``reached`` from the parentless ones.

    With at most one parent per node, a node that is not reached has a parent that is not
    reached either: walking up from one, the first node seen twice lies on a cycle.
    """
    node = next(i for i in range(len(parent)) if i not in reached)
    visited: set[int] = set()
    while node not in visited:
        visited.add(node)
        node = parent[node]
    return node


def _top_down(parent: list[int], children: list[list[int]]) -> list[int]:
    """Nodes reachable from the parentless ones, each after its parent (iterative: no recursion limit)."""
    order = [i for i, p in enumerate(parent) if p == -1]
    k = 0
    while k < len(order):
        order.extend(children[order[k]])
        k += 1
    return order
