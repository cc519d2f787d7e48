"""Write the built-in gripper files of this package from their upstream sources (run once, by hand).

    .venv/bin/python -m graspgrid.grippers.convert [--data ../shared/data] [--out graspgrid/grippers]

* ``franka_panda.yaml`` — the three convex parts (palm, two fingers) of ACRONYM's
  ``franka_gripper_collision_mesh.stl`` (already in the ACRONYM hand frame, fingers open).
* ``robotiq_2f85_linkage.xml`` — the 2F-85's linkage for the simulation (:func:`robotiq_linkage_mjcf`).
* ``umi_gripper.yaml`` / ``robotiq_2f85.yaml`` — mujoco_menagerie's MJCF compiled by MuJoCo at
  the open pose (all joints 0); every collision geom becomes the convex hull of its vertices
  there, grouped by the finger it moves with. The 2F-85's pad path comes from closing the
  model's own actuator with nothing between the pads (the linkage and its equality
  constraints decide where the pads go).

Vertices are written inline, rounded to 0.1 µm. The package needs only the written files.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import cast

import numpy as np

from graspgrid.grippers.description import ConvexPart

ROUND = 7


def _vec(v) -> str:
    return "[" + ", ".join(repr(round(float(x), ROUND) + 0.0) for x in v) + "]"


def _hull_points(points: np.ndarray) -> np.ndarray:
    return np.asarray(ConvexPart.from_points("p", points, decimals=ROUND).vertices)


def _write(path: Path, header: dict, parts: list[tuple[str, str, np.ndarray]], pads: dict, kinematics: dict, rest: dict) -> None:
    lines = [f"# {header.pop('comment')}", "format: graspgrid-gripper/1"]
    for k, v in header.items():
        lines.append(f"{k}: {json.dumps(v) if isinstance(v, str) else (_vec(v) if isinstance(v, (list, tuple, np.ndarray)) else v)}")
    lines.append("parts:")
    for name, body, pts in parts:
        lines.append(f"  - name: {name}")
        lines.append(f"    body: {body}")
        lines.append("    vertices:")
        lines.extend(f"      - {_vec(p)}" for p in _hull_points(pts))
    lines.append("pads:")
    for side, (part, lo, hi) in pads.items():
        lines.append(f"  {side}: {{part: {part}, lo: {_vec(lo)}, hi: {_vec(hi)}}}")
    lines.append("kinematics:")
    for k, v in kinematics.items():
        if k == "pad_path":
            lines.append("  pad_path:")
            lines.extend(f"    - {_vec(p)}" for p in v)
        else:
            lines.append(f"  {k}: {json.dumps(v)}")
    for k, v in rest.items():
        lines.append(f"{k}: {json.dumps(v) if not isinstance(v, dict) else '{' + ', '.join(f'{a}: {b}' for a, b in v.items()) + '}'}")
    path.write_text("\n".join(lines) + "\n")


def panda(data: Path, out: Path) -> None:
    import trimesh

    mesh = cast(trimesh.Trimesh, trimesh.load(data / "panda" / "acronym" / "franka_gripper_collision_mesh.stl"))
    parts = {}
    for p in mesh.split(only_watertight=False):
        c = p.bounds.mean(axis=0)
        parts["palm" if abs(c[0]) < 0.02 else ("left_finger" if c[0] > 0 else "right_finger")] = np.asarray(p.vertices)
    _write(
        out / "franka_panda.yaml",
        {
            "comment": "Franka Emika Panda hand: the three convex parts of ACRONYM's franka_gripper_collision_mesh.stl "
            "(NVlabs/acronym d02f58f, MIT), fingers open. Written by graspgrid.grippers.convert.",
            "name": "franka_panda",
            "description": "Franka Emika Panda hand, ACRONYM collision mesh (convex palm and tapered fingers).",
            "source": "NVlabs/acronym@d02f58fb3a556c3b719976e206cce0dce0103199 data/franka_gripper_collision_mesh.stl (MIT)",
            "tcp": [0.0, 0.0, 0.1034],
        },
        [(n, "palm" if n == "palm" else n, parts[n]) for n in ("palm", "left_finger", "right_finger")],
        {
            "left": ("left_finger", [0.0399, -0.0089, 0.0945], [0.0409, 0.0089, 0.1122]),
            "right": ("right_finger", [-0.0409, -0.0089, 0.0945], [-0.0399, 0.0089, 0.1122]),
        },
        {"type": "prismatic", "travel": 0.0399},
        {"max_opening": 0.0798, "grasp_force": 70.0, "masses": {"hand": 0.73, "finger": 0.015}},
    )


def _mj_geom_points(m, d, g) -> np.ndarray:
    """World-frame points of collision geom ``g`` (mesh vertices or box corners) (k,3) [m]."""
    import mujoco

    R, t = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
    elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        s = m.geom_size[g]
        v = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * s
    else:
        raise ValueError(f"geom type {m.geom_type[g]} not converted")
    return np.asarray(v, float) @ R.T + t


def _collision_geoms(m) -> list[int]:
    return [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]


def umi(data: Path, out: Path) -> None:
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(data / "grippers" / "umi_gripper" / "umi_gripper.xml"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    body = {"left_finger_holder": "right", "right_finger_holder": "left"}  # menagerie's right finger sits at +x
    parts: list[tuple[str, str, np.ndarray]] = []
    for g in _collision_geoms(m):
        b = m.body(m.geom_bodyid[g]).name
        mesh = m.mesh(m.geom_dataid[g]).name
        side = body.get(b)
        name = mesh if side is None else f"{side}_{mesh.split('_', 1)[1]}"  # left_finger, left_finger_holder, ...
        parts.append((name, "palm" if side is None else f"{side}_finger", _mj_geom_points(m, d, g)))
    pts = {n: p for n, _, p in parts}
    # hand frame: origin at the back of the base on the mount axis, approach = world +y, closing = world +x
    y0 = float(min(p[:, 1].min() for n, _, p in parts if n in ("base_link", "gopro")))
    origin = [0.0, y0, 0.11]
    lf = pts["left_finger"]
    x_in = float(lf[:, 0].min())
    face = lf[lf[:, 0] < x_in + 0.001]  # the flat inner face of the finger: the pad
    zlo, zhi = face[:, 2].min(), face[:, 2].max()  # world z = hand -y
    ylo, yhi = face[:, 1].min(), face[:, 1].max()  # world y = hand z
    ymid = 0.11
    pad_w = min(zhi - ymid, ymid - zlo)  # symmetric about the mount's plane (file coordinates stay world)
    _write_umi(out, parts, origin, x_in, ylo, yhi, ymid, pad_w)


def _write_umi(out, parts, origin, x_in, ylo, yhi, ymid, pad_w) -> None:
    path = out / "umi_gripper.yaml"
    _write(
        path,
        {
            "comment": "UMI gripper (Columbia AI and Robotics Lab, MIT) from mujoco_menagerie umi_gripper/ "
            "(04674c8, via kevinzakka/mujoco_menagerie 75df466): convex hulls of its collision meshes, fingers open. "
            "File coordinates are the menagerie model's world frame. Written by graspgrid.grippers.convert.",
            "name": "umi_gripper",
            "description": "UMI hand-held gripper: prismatic soft fingers; parts are convex hulls of the menagerie collision meshes.",
            "source": "google-deepmind/mujoco_menagerie umi_gripper/umi_gripper.xml @04674c8d0a4e12e33980a9e47fb604adc281fcc8 (MIT)",
            "tcp": [0.0, float((ylo + yhi) / 2), 0.11],
        },
        parts,
        {
            "left": ("left_finger", [x_in, ylo, ymid - pad_w], [x_in + 0.001, yhi, ymid + pad_w]),
            "right": ("right_finger", [-x_in - 0.001, ylo, ymid - pad_w], [-x_in, yhi, ymid + pad_w]),
        },
        {"type": "prismatic", "travel": round(x_in, 7)},
        {"max_opening": round(2 * x_in, 7), "grasp_force": 20.0, "masses": {"hand": 0.5, "finger": 0.080081}},
    )
    text = path.read_text().replace(
        "format: graspgrid-gripper/1\n",
        "format: graspgrid-gripper/1\nframe: {origin: " + _vec(origin) + ", approach: [0.0, 1.0, 0.0], closing: [1.0, 0.0, 0.0]}\n",
    )
    path.write_text(text)


def robotiq(data: Path, out: Path) -> None:
    import mujoco

    xml = data / "grippers" / "robotiq_2f85" / "2f85.xml"
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    side_of = {"right": "left", "left": "right"}  # menagerie's right_* bodies sit at +x
    groups: dict[str, list[np.ndarray]] = {}
    for g in _collision_geoms(m):
        b = m.body(m.geom_bodyid[g]).name
        if b in ("base_mount", "base"):
            groups.setdefault(b, []).append(_mj_geom_points(m, d, g))
            continue
        side, member = b.split("_", 1)
        key = f"{side_of[side]}_{'finger' if member in ('follower', 'pad') else member}"
        groups.setdefault(key, []).append(_mj_geom_points(m, d, g))
    parts = []
    for key, pts in groups.items():
        body = "palm" if key in ("base_mount", "base") else ("left_finger" if key.startswith("left") else "right_finger")
        parts.append((key, body, np.concatenate(pts)))
    pad_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("right_pad1", "right_pad2")]

    def pad_box():
        p = np.concatenate([_mj_geom_points(m, d, g) for g in pad_geoms])
        return p.min(0), p.max(0)

    lo0, hi0 = pad_box()
    # close with the model's own actuator (nothing between the pads) and record the +x pad's centre
    path = [(lo0 + hi0) / 2]
    d.ctrl[:] = 255.0
    for _ in range(3000):
        mujoco.mj_step(m, d)
        if _ % 100 == 99:
            lo, hi = pad_box()
            path.append((lo + hi) / 2)
    path_a = np.asarray(path)
    keep = [0] + [i for i in range(1, len(path_a)) if np.linalg.norm(path_a[i] - path_a[i - 1]) > 2e-4]
    path_a = path_a[keep]
    _write(
        out / "robotiq_2f85.yaml",
        {
            "comment": "Robotiq 2F-85 (ROS-Industrial, BSD-2-Clause) from mujoco_menagerie robotiq_2f85/ (04674c8, via "
            "kevinzakka/mujoco_menagerie 75df466): convex hulls of its collision geoms per linkage member, open pose "
            "(all joints 0); the pad path from closing the model's actuator. Written by graspgrid.grippers.convert.",
            "name": "robotiq_2f85",
            "description": "Robotiq 2F-85 adaptive gripper: four-bar linkage fingers; the closing region is the bounding box of the swept pads.",
            "source": "google-deepmind/mujoco_menagerie robotiq_2f85/2f85.xml @04674c8d0a4e12e33980a9e47fb604adc281fcc8 (BSD-2-Clause)",
            "tcp": [0.0, 0.0, float((lo0[2] + hi0[2]) / 2)],
        },
        parts,
        {
            "left": ("left_finger", lo0, hi0),
            "right": ("right_finger", [-hi0[0], lo0[1], lo0[2]], [-lo0[0], hi0[1], hi0[2]]),
        },
        {
            "type": "linkage",
            "joints": [
                "right_driver_joint",
                "right_coupler_joint",
                "right_spring_link_joint",
                "right_follower_joint",
                "left_driver_joint",
                "left_coupler_joint",
                "left_spring_link_joint",
                "left_follower_joint",
            ],
            "pad_path": path_a,
        },
        {
            "max_opening": round(float(2 * lo0[0]), 7),
            "grasp_force": 235.0,
            "closing_speed": 0.15,
            "masses": {"hand": 0.777441, "finger": 0.0595},
            "simulation": {"model": "mjcf", "mjcf": "robotiq_2f85_linkage.xml"},
        },
    )
    robotiq_linkage_mjcf(data, out)


def _swap_side(name: str) -> str:
    """menagerie's right_* sits at +x, graspgrid's left finger: swap the side prefixes."""
    for a, b in (("right_", "left_"), ("left_", "right_")):
        if name.startswith(a):
            return b + name[len(a) :]
    return name


def robotiq_linkage_mjcf(data: Path, out: Path) -> None:
    """``robotiq_2f85_linkage.xml``: menagerie's 2f85.xml without geometry, sides named as graspgrid's.

    Kept: bodies, inertials, joints (and their defaults), the tendon, the equality constraints and the
    contact exclusions; dropped: meshes, materials, geoms, sites and the
    visual-only silicone pad bodies. The actuator is kept to name the drive's transmission (the simulation
    replaces it by force motors on it). The collision geometry comes from the gripper file's convex parts,
    put on the bodies of the same names.
    """
    import xml.etree.ElementTree as ET

    src = data / "grippers" / "robotiq_2f85" / "2f85.xml"
    root = ET.parse(src).getroot()
    for tag in ("asset", "option"):
        for el in root.findall(tag):
            root.remove(el)
    root.find("compiler").attrib.pop("meshdir", None)  # type: ignore[union-attr]
    parents = {c: p for p in root.iter() for c in p}
    for el in list(root.iter()):
        if el.tag in ("geom", "site", "mesh") or (el.tag == "body" and el.get("name", "").endswith("silicone_pad")):
            parents[el].remove(el)
    for el in list(root.iter("default")):
        if el.get("class") in ("visual", "collision"):
            parents[el].remove(el)
    for el in root.iter():
        for key in ("name", "body1", "body2", "joint", "joint1", "joint2", "tendon"):
            if key in el.attrib:
                el.set(key, _swap_side(el.get(key, "")))
    # the pad-carrying member (follower) is named after the gripper file's finger part it carries
    for el in root.iter():
        for key in ("name", "body1", "body2"):
            if el.get(key, "").endswith("_follower"):
                el.set(key, el.get(key, "").replace("_follower", "_finger"))
    ET.indent(root)
    text = ET.tostring(root, encoding="unicode")
    header = (
        "<!-- Robotiq 2F-85 linkage (bodies, inertials, joints, tendon, equality constraints, the actuator's transmission) from "
        "google-deepmind/mujoco_menagerie robotiq_2f85/2f85.xml @04674c8d0a4e12e33980a9e47fb604adc281fcc8 "
        "(BSD-2-Clause, ROS-Industrial), without geometry; menagerie's right_* bodies (+x) are named left_* here, "
        "its *_follower bodies *_finger. Written by graspgrid.grippers.convert. -->\n"
    )
    (out / "robotiq_2f85_linkage.xml").write_text(header + text + "\n")


def main(argv=None) -> int:
    here = Path(__file__).resolve().parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=here.parents[2] / ".." / "shared" / "data")
    ap.add_argument("--out", type=Path, default=here)
    a = ap.parse_args(argv)
    panda(a.data, a.out)
    umi(a.data, a.out)
    robotiq(a.data, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
