"""The stored form of a gripper: its normalized description as JSON, self-contained and exact.

A gripper uploaded to the controller is kept in the results store (``grippers/<id>.json``,
:class:`graspgrid.io.object_store.ObjectStore`) under its content hash, so that workers on any node
rebuild the very description the upload validated. The stored form is the
:class:`~graspgrid.grippers.description.GripperDescription` itself, not the uploaded YAML: every part's
hull vertices and faces in the hand frame [m] (meshes already resolved, the frame and
scale already applied), the pads, kinematics and limits. JSON floats round-trip exactly,
so the rebuilt description has the same content hash, which :func:`description_from_stored`
checks::

    {"format": "graspgrid-gripper-description/1", "id": "<16 hex>", "name": ...,
     "summary": {...gripper_summary...}, "description": GripperDescription.to_dict() + notes}
"""

from __future__ import annotations

import json
from collections.abc import Mapping

from graspgrid.errors import ChunkFileError
from graspgrid.grippers.description import Box, ConvexPart, GripperDescription, Part

STORED_FORMAT = "graspgrid-gripper-description/1"


def gripper_summary(desc: GripperDescription) -> dict:
    """What a gripper listing shows: name, content hash, max opening [m], parts, kinematics type."""
    return {
        "name": desc.name,
        "content_hash": desc.content_hash(),
        "max_opening": round(desc.max_opening, 9),
        "num_parts": len(desc.collision_parts),
        "kinematics": desc.kinematics,
    }


def description_to_stored(desc: GripperDescription) -> bytes:
    """The stored form of ``desc`` (UTF-8 JSON, keys sorted: equal descriptions give equal bytes)."""
    d = {**desc.to_dict(), "notes": desc.notes}
    if desc.simulation_mjcf:
        d["simulation_mjcf"] = desc.simulation_mjcf  # the linkage MJCF's text: workers simulate from it
    doc = {"format": STORED_FORMAT, "id": desc.content_hash(), "name": desc.name, "summary": gripper_summary(desc), "description": d}
    return json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()


def _vec(v) -> tuple[float, float, float]:
    x, y, z = v
    return (float(x), float(y), float(z))


def _part(d: Mapping) -> Part:
    if "vertices" in d:
        faces = tuple((int(a), int(b), int(c)) for a, b, c in d["faces"])
        return ConvexPart(d["name"], tuple(_vec(v) for v in d["vertices"]), faces)
    return Box(d["name"], _vec(d["center"]), _vec(d["half_extents"]))


def _pair(v) -> tuple[float, float]:
    a, b = v
    return (float(a), float(b))


def description_from_stored(data: bytes, expected_id: str | None = None) -> GripperDescription:
    """The description in a stored form; ChunkFileError if it is unreadable or not ``expected_id``'s."""
    try:
        doc = json.loads(data)
        if doc.get("format") != STORED_FORMAT:
            raise ValueError(f"format {doc.get('format')!r} is not {STORED_FORMAT}")
        d = doc["description"]
        desc = GripperDescription(
            name=d["name"],
            palm=tuple(_part(p) for p in d["palm"]),
            left_finger=_part(d["left_finger"]),
            right_finger=_part(d["right_finger"]),
            pad_y=_pair(d["pad_y"]),
            pad_z=_pair(d["pad_z"]),
            finger_travel=float(d["finger_travel"]),
            max_grasp_force=float(d["max_grasp_force"]),
            hand_mass=float(d["hand_mass"]),
            finger_mass=float(d["finger_mass"]),
            notes=str(d.get("notes", "")),
            left_links=tuple(_part(p) for p in d["left_links"]),
            right_links=tuple(_part(p) for p in d["right_links"]),
            kinematics=d["kinematics"],
            closing_speed=float(d["closing_speed"]),
            swept_region=None if d["swept_region"] is None else _part(d["swept_region"]),  # type: ignore[arg-type]
            pad_path=tuple(_vec(p) for p in d["pad_path"]),
            simulation_mjcf=str(d.get("simulation_mjcf", "")),
        )
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise ChunkFileError(f"stored gripper {expected_id or ''}: unreadable ({e.__class__.__name__}: {e})") from None
    gid = desc.content_hash()
    if expected_id is not None and gid != expected_id:
        raise ChunkFileError(f"stored gripper {expected_id} rebuilds as {gid}: the store copy is not that gripper")
    return desc
