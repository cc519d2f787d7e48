"""``graspgen``: GraspGen's grasp files, the data set's JSON (``grasps{transforms, object_in_gripper, confidence}``)
and the inference output's Isaac grasp YAML (``format: isaac_grasp``); poses in the gripper's own ACRONYM frame
(package docstring). Written as the JSON. The YAML is read with aliases refused (no expansion of a small file)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from graspgrid.errors import GraspSetError
from graspgrid.grippers.description import GripperDescription
from graspgrid.io.grasp_formats.validate import check_count, checked, checked_scores, from_quats


def _yaml_no_aliases(text: str):
    import yaml

    class Loader(yaml.SafeLoader):
        def compose_node(self, parent, index):  # aliases could expand a small file into a huge document
            if self.check_event(yaml.AliasEvent):
                raise GraspSetError("YAML aliases are not allowed in a grasp file", field="file")
            return super().compose_node(parent, index)

    try:
        return yaml.load(text, Loader=Loader)  # a SafeLoader subclass
    except yaml.YAMLError as e:
        raise GraspSetError(f"not readable YAML ({e})", field="file") from None


def read_graspgen(data: bytes, max_grasps: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(poses (N,4,4) [m], confidences (N,) or None) of a GraspGen JSON or Isaac grasp YAML file's bytes."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise GraspSetError("not UTF-8 text", field="file") from None
    if text.lstrip()[:1] == "{":
        g = graspgen_json(data)
        T = g["transforms"]
        check_count(len(T), max_grasps, "grasps/transforms")
        return checked(T, "grasps/transforms"), checked_scores(g.get("confidence"), len(T), "grasps/confidence")
    doc = _yaml_no_aliases(text)
    if not isinstance(doc, dict) or doc.get("format") != "isaac_grasp" or not isinstance(doc.get("grasps"), dict):
        raise GraspSetError("neither GraspGen JSON nor an isaac_grasp YAML (format: isaac_grasp, grasps: {...})", field="format")
    grasps = doc["grasps"]
    check_count(len(grasps), max_grasps, "grasps")
    pos = np.empty((len(grasps), 3))
    quat = np.empty((len(grasps), 4))
    conf = np.empty(len(grasps))
    has_conf = None
    for i, g in enumerate(grasps.values()):
        try:
            o = g["orientation"]
            xyz, w = o["xyz"], o["w"]
            if not (len(g["position"]) == 3 and len(xyz) == 3):
                raise ValueError("position and orientation.xyz need 3 numbers")
            pos[i] = [float(v) for v in g["position"]]
            quat[i] = [float(w), *(float(v) for v in xyz)]
            c = g.get("confidence")
            if has_conf is None:
                has_conf = c is not None
            if has_conf != (c is not None):
                raise ValueError("confidence given for some grasps only")
            conf[i] = float(c) if c is not None else np.nan
        except KeyError as e:
            raise GraspSetError(f"missing {e.args[0]!r}", field="grasps", row=i) from None
        except (TypeError, ValueError) as e:
            raise GraspSetError(str(e), field="grasps", row=i) from None
    return from_quats(pos, quat, "grasps"), checked_scores(conf if has_conf else None, len(conf), "grasps/confidence")


def graspgen_json(data: bytes) -> dict:
    """GraspGen's JSON layout decoded: ``transforms`` (N,4,4) float64 (unchecked), and the ``grasps`` lists
    ``object_in_gripper``, ``sim_status``, ``confidence`` where present, ``record``: the ``graspgrid`` record or {}."""
    try:
        d = json.loads(data)
        grasps = d["grasps"]
        T = np.asarray(grasps["transforms"], np.float64)
    except KeyError as e:
        raise GraspSetError("missing from the GraspGen JSON", field=f"grasps/{e.args[0]}" if e.args[0] != "grasps" else "grasps") from None
    except (ValueError, TypeError, RecursionError) as e:
        raise GraspSetError(f"not a GraspGen grasp file ({type(e).__name__}: {e})", field="grasps/transforms") from None
    if T.size == 0:
        T = np.zeros((0, 4, 4))  # an empty export writes []
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise GraspSetError(f"must be (N,4,4), got shape {T.shape}", field="grasps/transforms")
    out: dict = {"transforms": T, "record": d.get("graspgrid") or {}}
    for key in ("object_in_gripper", "sim_status", "confidence"):
        if grasps.get(key) is not None:
            out[key] = grasps[key]
    return out


def write_graspgen(T: np.ndarray, s: np.ndarray | None, name: str, gripper: GripperDescription) -> bytes:
    """GraspGen JSON bytes of poses ``T`` (N,4,4) [m]: ``object_in_gripper`` all true (GraspGen's mask of
    positives), the scores as ``confidence``."""
    grasps: dict[str, Any] = {"transforms": T.tolist(), "object_in_gripper": [True] * len(T)}
    if s is not None:
        grasps["confidence"] = s.tolist()
    doc = {"object": {"file": name, "scale": 1.0}, "grasps": grasps, "graspgrid": {"format": "grasp set", "gripper": gripper.name}}
    return json.dumps(doc).encode()  # json writes floats as repr: they read back bit for bit
