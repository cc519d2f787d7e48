"""The hand of a linkage gripper in the MuJoCo model: the gripper's own linkage MJCF with its convex parts on it.

A linkage gripper's description carries the text of an MJCF (``simulation_mjcf``, from the
gripper file's ``simulation: {model: mjcf, mjcf: FILE}``) that holds the linkage only: bodies,
inertials, joints, tendons, equality constraints, contact exclusions and one actuator that
names the drive's transmission, written in the hand frame with every joint at 0 = open. The
collision geometry is not taken from the MJCF: each convex part of the description (the very
parts the collision filter uses) becomes a mesh (or box) geom on the MJCF body of the part's
name, its hand-frame vertices expressed in that body's frame at the open pose. So the filter
and the simulation see the same solids, and the linkage decides how they move. Before MuJoCo
reads it, the MJCF must pass :mod:`graspgrid.simulation.mjcf_allowlist` (an MJCF is data: no
includes, no files, no geometry), uploaded, stored and built-in alike.

Drive (force-controlled closing)
--------------------------------
The MJCF's actuator is replaced by two force motors on its transmission (a tendon or a joint;
two, so the control layout is the prismatic hand's: motor, motor, hand_z, hand_rx), each
``torque / 2`` with control 0 / 1. A linkage turns a drive torque into a pad force with a
ratio that changes along the stroke; the torque is the one that does the work of the pad force
over the free stroke: per finger ``F * travel = tau_joint * range_joint``, i.e. a transmission
force ``f = 2 F travel / range`` (``range`` the transmission's range: for a fixed tendon the
coefficient-weighted sum of its joints' ranges). ``F`` is the gripper's own grasp force
(the gripper file's ``grasp_force``, [N]; the 2F-85's 235 N is Robotiq's maximum grip force)
and the free closing speed the gripper's ``closing_speed`` [m/s] (the spec's when the file
states none): the drive joints' dampers are set so that each pad closes at that speed when
nothing resists (the MJCF's own damping on them is replaced). Everything else about the
joints (ranges, armature, springs, constraint softness) is the MJCF's.

Fingers for the sensors
-----------------------
Each side's top linkage bodies (the ancestors below the palm of the bodies that carry that
side's parts) are grouped under one fixed, massless body ``left_finger_linkage`` /
``right_finger_linkage``, so "the object touches the left finger" is one contact sensor on
that subtree (any member: driver, coupler, spring link, follower).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from graspgrid.errors import SpecError
from graspgrid.geometry.transforms import matrix_to_quat
from graspgrid.grippers.description import Box, ConvexPart, GripperDescription, LinkageSimulationUnsupported, Part
from graspgrid.grippers.files import gripper_from_upload
from graspgrid.simulation.mjcf_allowlist import check_linkage_mjcf
from graspgrid.simulation.spec import SimulationSpec


@dataclass
class LinkageHand:
    """The pieces of the model's MJCF for a linkage hand (strings are MJCF fragments).

    assets : mesh assets of the convex parts. defaults : the linkage's default classes.
    bodies : the linkage's body tree with the collision and pad geoms, to go inside the hand body.
    sections : its tendon / equality / contact sections. motors : the two drive motors.
    finger_joints : (2,) the joints the ``fingers`` sensors read (the drive's joints) [rad].
    touch_subtrees : (left, right) bodies whose subtrees are each finger.
    mass : total mass [kg]; inertia_x : moment of inertia about the closing axis through the TCP [kg m^2].
    torque : the drive's transmission force [N m for a rotary drive].
    """

    assets: list[str]
    defaults: str
    bodies: str
    sections: str
    motors: str
    finger_joints: tuple[str, str]
    touch_subtrees: tuple[str, str]
    mass: float
    inertia_x: float
    torque: float


def _f(*vals) -> str:
    return " ".join(repr(float(v)) for v in vals)


def _pose(m: mujoco.MjModel, d: mujoco.MjData, body: str) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), rotation (3,3) body -> hand) of an MJCF body at the open pose; SpecError if none."""
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body)
    if b < 0:
        raise SpecError(f"gripper {body!r}: the linkage MJCF has no body of this part's name")
    return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()


# Geom classes: palm ("hand") and fingers collide with the object, not with each other, except that the
# left finger's members collide with the right finger's (contype & conaffinity = 4): closing on nothing, the
# pads stop on each other, as the real gripper's do (and the recorded pad path ends there).
FINGER_CLASSES = (
    '<default class="hand_left"><geom contype="5" conaffinity="2"/></default>'
    '<default class="hand_right"><geom contype="1" conaffinity="6"/></default>'
)


def _part_geom(part: Part, name: str, pos: np.ndarray, R: np.ndarray, assets: list[str], cls: str) -> str:
    """A hand geom of class ``cls`` for ``part`` on a body at (pos, R) in the hand frame (a mesh asset is appended)."""
    if isinstance(part, ConvexPart):
        v, f = part.mesh_arrays()
        local = (np.asarray(v, float) - pos) @ R  # R^T (v - pos), row-wise
        assets.append(
            f'<mesh name="{name}_mesh" vertex="{_f(*local.ravel())}" face="{" ".join(str(int(x)) for x in np.asarray(f).ravel())}"/>'
        )
        return f'<geom name="{name}" type="mesh" mesh="{name}_mesh" class="{cls}"/>'
    return _box_on_body(part, name, pos, R, cls)


def _box_on_body(box: Box, name: str, pos: np.ndarray, R: np.ndarray, cls: str) -> str:
    """A box geom, axis-aligned in the hand frame at the open pose, on a body at (pos, R)."""
    c = R.T @ (np.asarray(box.center) - pos)
    q = matrix_to_quat(R.T[None])[0]
    return f'<geom name="{name}" type="box" pos="{_f(*c)}" quat="{_f(*q)}" size="{_f(*box.half_extents)}" class="{cls}"/>'


def _group_side(root: ET.Element, parents: dict, bodies: set[str], stop: set[str], side: str) -> str:
    """Put the top bodies of one side (ancestors of ``bodies`` below a ``stop`` body) under one fixed body."""
    by_name = {el.get("name"): el for el in root.iter("body")}
    tops: list[ET.Element] = []
    for name in sorted(bodies):
        el = by_name[name]
        while parents[el].tag == "body" and parents[el].get("name") not in stop:
            el = parents[el]
        if el not in tops:
            tops.append(el)
    parent = parents[tops[0]]
    if any(parents[t] is not parent for t in tops):
        raise SpecError(f"gripper: the linkage MJCF's {side} finger bodies hang from different palm bodies")
    group = ET.Element("body", {"name": f"{side}_finger_linkage"})
    parent.insert(list(parent).index(tops[0]), group)
    for t in tops:
        parent.remove(t)
        group.append(t)
    return group.get("name", "")


def _drive(root: ET.Element, m: mujoco.MjModel) -> tuple[str, str, list[tuple[str, float]], float]:
    """(transmission kind 'tendon' / 'joint', its name, [(joint, coefficient)], its range) of the MJCF's actuator."""
    acts = [a for sec in root.findall("actuator") for a in sec]
    if len(acts) != 1:
        raise SpecError(f"gripper: the linkage MJCF must have exactly one actuator (the drive), has {len(acts)}")
    act = acts[0]
    if act.get("tendon"):
        name = act.get("tendon", "")
        t = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, name)
        joints = []
        for k in range(int(m.tendon_adr[t]), int(m.tendon_adr[t] + m.tendon_num[t])):
            if m.wrap_type[k] != mujoco.mjtWrap.mjWRAP_JOINT:
                raise SpecError(f"gripper: the linkage MJCF's drive tendon {name!r} must be a fixed (joint) tendon")
            joints.append((m.joint(int(m.wrap_objid[k])).name, float(m.wrap_prm[k])))
        kind = "tendon"
    elif act.get("joint"):
        name = act.get("joint", "")
        joints, kind = [(name, 1.0)], "joint"
    else:
        raise SpecError("gripper: the linkage MJCF's actuator must drive a tendon or a joint")
    span = 0.0
    for j, coef in joints:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        lo, hi = m.jnt_range[jid]
        if not m.jnt_limited[jid] or hi <= lo:
            raise SpecError(f"gripper: the linkage MJCF's drive joint {j!r} needs a range (open 0 .. closed)")
        span += abs(coef) * float(hi - lo)
    return kind, name, joints, span


def linkage_hand(gripper: GripperDescription, spec: SimulationSpec) -> LinkageHand:
    """The MJCF pieces of ``gripper``'s linkage hand (module docstring); LinkageSimulationUnsupported without an MJCF."""
    if not gripper.simulation_mjcf:
        raise LinkageSimulationUnsupported(
            f"gripper {gripper.name!r}: linkage fingers need a linkage MJCF to simulate "
            "(gripper file: simulation: {model: mjcf, mjcf: FILE})"
        )
    check_linkage_mjcf(gripper.simulation_mjcf)  # before MuJoCo reads it: no includes, no files, no geometry
    try:
        root = ET.fromstring(gripper.simulation_mjcf)
        m = mujoco.MjModel.from_xml_string(gripper.simulation_mjcf)
    except (ET.ParseError, ValueError) as e:
        raise SpecError(f"gripper {gripper.name!r}: the linkage MJCF does not load: {e}") from None
    comp = root.find("compiler")
    if comp is None or comp.get("angle") != "radian":
        raise SpecError(f'gripper {gripper.name!r}: the linkage MJCF must set <compiler angle="radian"/>')
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # qpos0: every joint at 0, the open pose
    kind, drive, drive_joints, span = _drive(root, m)

    assets: list[str] = []
    by_name = {el.get("name"): el for el in root.iter("body")}
    side_bodies: dict[str, set[str]] = {"left": set(), "right": set()}
    named: list[tuple[Part, str, str]] = [(p, f"palm{i}", "") for i, p in enumerate(gripper.palm)]
    for side in ("left", "right"):
        parts = gripper.finger_parts(side)
        named += [(p, n, side) for p, n in zip(parts, [f"{side}_finger_geom"] + [f"{side}_link{i}" for i in range(1, len(parts))])]
    for part, geom_name, side in named:
        pos, R = _pose(m, d, part.name)
        by_name[part.name].append(ET.fromstring(_part_geom(part, geom_name, pos, R, assets, f"hand_{side}" if side else "hand")))
        if side:
            side_bodies[side].add(part.name)
    for side in ("left", "right"):
        carrier = gripper.finger_parts(side)[0].name
        pos, R = _pose(m, d, carrier)
        by_name[carrier].append(ET.fromstring(_box_on_body(gripper.pad(side), f"{side}_pad", pos, R, "pad")))
    parents = {c: p for p in root.iter() for c in p}
    palm_bodies = {p.name for p in gripper.palm}
    touch = tuple(_group_side(root, parents, side_bodies[side], palm_bodies, side) for side in ("left", "right"))

    # the drive: force motors replace the actuator; dampers give the free closing speed
    force = gripper.max_grasp_force
    speed = gripper.closing_speed or spec.closing_speed
    torque = 2.0 * force * gripper.finger_travel / span
    coef_sum = sum(abs(c) for _, c in drive_joints)
    qdot = speed * span / (gripper.finger_travel * coef_sum)  # joint speed at the free closing speed [rad/s]
    joint_els = {el.get("name"): el for el in root.iter("joint")}
    for j, coef in drive_joints:
        joint_els[j].set("damping", repr(abs(coef) * torque / qdot))
    motors = "\n    ".join(f'<motor name="drive_motor{i}" {kind}="{drive}" gear="{torque / 2!r}" ctrlrange="0 1"/>' for i in range(2))
    fj = [j for j, _ in drive_joints]
    finger_joints = (fj[0], fj[1] if len(fj) > 1 else fj[0])

    mass, inertia_x = _mass_and_inertia(m, d, gripper.tcp_z)
    defaults = FINGER_CLASSES + "".join(
        ET.tostring(c, encoding="unicode") for sec in root.findall("default") for c in sec if c.tag == "default"
    )
    world = root.find("worldbody")
    bodies = "".join(ET.tostring(b, encoding="unicode") for b in ([] if world is None else world.findall("body")))
    sections = "".join(ET.tostring(s, encoding="unicode") for tag in ("contact", "tendon", "equality") for s in root.findall(tag))
    return LinkageHand(
        assets=assets,
        defaults=defaults,
        bodies=bodies,
        sections=sections,
        motors=motors,
        finger_joints=finger_joints,
        touch_subtrees=(touch[0], touch[1]),
        mass=mass,
        inertia_x=inertia_x,
        torque=torque,
    )


def _mass_and_inertia(m: mujoco.MjModel, d: mujoco.MjData, tcp_z: float) -> tuple[float, float]:
    """Total mass [kg] and moment of inertia about the x axis through (0, 0, tcp_z) [kg m^2], open pose."""
    mass = float(m.body_mass[1:].sum())
    inertia = 0.0
    for b in range(1, m.nbody):
        R = d.ximat[b].reshape(3, 3)
        Ib = R @ np.diag(m.body_inertia[b]) @ R.T
        dy, dz = d.xipos[b][1], d.xipos[b][2] - tcp_z
        inertia += float(Ib[0, 0] + m.body_mass[b] * (dy * dy + dz * dz))
    return mass, inertia


def load_uploaded_gripper(text: bytes, meshes: dict[str, bytes]) -> GripperDescription:
    """The upload gate: an uploaded gripper file and its mesh files as a description the simulation can build.

    :func:`graspgrid.grippers.files.gripper_from_upload` parses and checks the geometry; a linkage hand's
    MJCF must then also pass the allow-list, load in MuJoCo and fit the parts, so a bad one fails at the
    upload (a 422 naming it) rather than in a worker. SpecError either way.
    """
    desc = gripper_from_upload(text, meshes)
    if desc.simulation_mjcf:
        linkage_hand(desc, SimulationSpec())
    return desc
