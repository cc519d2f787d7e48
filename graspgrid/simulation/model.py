"""The MuJoCo model of one object in the gripper, built from the core's gripper description.

One compiled model per (object, simulation spec); the grasp pose enters only as the
initial state, so a whole batch of grasps of one object shares the model.

World frame = hand frame
------------------------
The model is written in the ACRONYM hand frame (origin at the hand base, approach +z,
fingers along ±x). The hand sits at the world origin on two driven joints, and the
object is a free body whose initial pose is the object's pose *in the hand frame*,
``inv(T_grasp)``. With no gravity this is physically the same as placing the hand at
``T_grasp`` in the object frame, and it makes the grasp pure state.

The object body's frame is the object's centre of mass with the object frame's axes
(the hull vertices are shifted by ``-com``), not the mesh's own origin. A mesh may lie
metres from its origin (ACRONYM's meshes do); a body frame there would put the free
joint's reference point metres from the solid, so every small rotation is a large
translation of that point: MuJoCo's free-joint velocities become ill-conditioned and
the position sensor would report the motion of a far point instead of the object's.
With the body frame at the centre of mass the physics does not depend on where the
mesh's origin is.

Bodies, joints and actuators
----------------------------
* ``hand`` — the palm boxes of :class:`~graspgrid.grippers.description.GripperDescription`, mass
  ``hand_mass``; joints ``hand_z`` (slide along the approach axis) and ``hand_rx``
  (hinge about the closing axis through the TCP, z = ``tcp_z``). Each is driven by a
  critically damped position servo (natural frequency ``hand_servo_frequency``) on a
  joint with armature ``hand_armature_*`` standing in for the robot arm. The servo
  targets are the prescribed shaking trajectory (open-loop controls).
* ``left_finger`` / ``right_finger`` — the finger boxes, on slide joints ``left`` /
  ``right`` (0 = open ... ``finger_travel`` = closed, range-limited), coupled by an
  equality ``right = left``. Each is pushed closed by a motor of ``grasp_force`` [N]
  (control 0 or 1) against a joint damper ``grasp_force / closing_speed``. The finger
  box's inner face over the description's pad_y / pad_z range is the pad; the whole
  box collides (as in the collision filter).
* linkage grippers (``kinematics: linkage``) instead carry the gripper's own linkage MJCF
  under the hand body: its bodies, joints, tendon and equality constraints, the same convex
  parts on the bodies of their names, force motors on its drive (see
  :mod:`~graspgrid.simulation.linkage`: the gripper's grasp force and closing speed).
* ``left_pad`` / ``right_pad`` — every gripper's pads (:meth:`GripperDescription.pad`) as their
  own box geoms on the pad-carrying finger body. They never collide (contype / conaffinity 0,
  group 4): colliding pads inside the finger solids would add contacts and change every
  label; the collision geometry stays exactly the filter's parts. They are for the pad
  position sensors (a linkage hand's opening and in-gripper test) and for viewers.
* ``object`` — free joint; one mesh geom per convex piece of the decomposition;
  explicit inertia of the watertight mesh at ``spec.density``.

Hand geoms never collide with each other (contype 1 / conaffinity 2; object 2 / 1).
Contacts, finger limits and the finger coupling use ``solref = (solref_timeconst,
solref_dampratio)``. Integrator implicitfast (the dampers and servos are implicit);
friction cones per ``spec.cone`` (elliptic by default); MuJoCo's auto-reset on bad accelerations is disabled, so a
diverging simulation shows up as NaN / runaway values in the sensors (see rollout.py).

Sensors (one row per step; :data:`SENSOR_LAYOUT`)
-------------------------------------------------
clock [s] · object COM position in the hand frame (3) [m] · object inertial-frame
orientation in the hand frame (4, w x y z) · finger joint positions (2) [m; a linkage
hand's drive joints, rad] · whether the object touches the left / right finger (2, contact
counts; a linkage finger is the subtree of all its members) · the left and right pad geoms'
centres in the hand frame (6) [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from graspgrid.errors import MeshError
from graspgrid.geometry.transforms import matrix_to_quat
from graspgrid.grippers.description import ConvexPart, GripperDescription, Part
from graspgrid.objects.mesh import GraspObject
from graspgrid.simulation.decomposition import Decomposition, decompose
from graspgrid.simulation.spec import SimulationSpec

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
SENSOR_LAYOUT = {"clock": (0, 1), "pos": (1, 4), "quat": (4, 8), "fingers": (8, 10), "touch": (10, 12), "pads": (12, 18)}
NSENSOR = 18


@dataclass(frozen=True)
class PadOpening:
    """The distance between the pads from the pad sensors (linkage hands, whose joints are not the opening).

    left_x0, right_x0 : the pad geoms' x in the hand frame when open [m]. max_opening : [m].
    closed : the opening [m] at or below which the pads count as closed on nothing (no object between them).
    """

    left_x0: float
    right_x0: float
    max_opening: float
    closed: float

    def opening(self, row: np.ndarray) -> float:
        """The opening [m] in one sensor row: the open distance less both pads' travel along x."""
        pads = row[slice(*SENSOR_LAYOUT["pads"])]
        return float(self.max_opening - ((self.left_x0 - pads[0]) + (pads[3] - self.right_x0)))


MIN_CLOSED_GAP = 0.0005  # m: pads closer than this (or than the described fully closed opening) hold nothing between them


@dataclass
class GraspModel:
    """A compiled model plus what is needed to turn grasp poses into initial states.

    model : the MjModel. spec : the simulation spec. gripper : the gripper description.
    decomposition : the object's convex pieces. xml : the MJCF it was compiled from.
    """

    model: mujoco.MjModel
    spec: SimulationSpec
    gripper: GripperDescription
    decomposition: Decomposition
    xml: str
    com: np.ndarray  # (3,) object centre of mass in the object frame [m]: the object body's origin

    def __post_init__(self) -> None:
        self.com = np.asarray(self.com, np.float64).reshape(3)
        m = self.model
        self.nstate = mujoco.mj_stateSize(m, STATE_SPEC)
        d = mujoco.MjData(m)
        self.base_state = np.empty(self.nstate)
        mujoco.mj_getState(m, d, self.base_state, STATE_SPEC)
        # FULLPHYSICS begins with time (1), then qpos: the object's 7 free-joint numbers.
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object")
        self.object_state_slice = slice(1 + int(m.jnt_qposadr[jid]), 1 + int(m.jnt_qposadr[jid]) + 7)
        self._controls = _controls(self.spec, m)
        self.pad_opening: PadOpening | None = None
        if self.gripper.kinematics != "prismatic":
            mujoco.mj_setState(m, d, self.base_state, STATE_SPEC)
            mujoco.mj_forward(m, d)
            g = self.gripper
            closed = max(g.max_opening - 2 * g.finger_travel, MIN_CLOSED_GAP)
            pads = d.sensordata[slice(*SENSOR_LAYOUT["pads"])]
            self.pad_opening = PadOpening(float(pads[0]), float(pads[3]), g.max_opening, closed)

    def initial_states(self, hand_poses: np.ndarray) -> np.ndarray:
        """(N, nstate) initial states for (N,4,4) hand poses in the object frame [m]."""
        T = np.asarray(hand_poses, np.float64)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"hand poses must be (N,4,4), got {T.shape}")
        R, t = T[:, :3, :3], T[:, :3, 3]
        Rinv = np.transpose(R, (0, 2, 1))
        # the body origin is the centre of mass: its hand-frame position is inv(T) @ com
        p = np.einsum("nij,nj->ni", Rinv, self.com[None, :] - t)
        q = matrix_to_quat(Rinv) if len(T) else np.zeros((0, 4))
        states = np.repeat(self.base_state[None, :], len(T), axis=0)
        states[:, self.object_state_slice] = np.concatenate([p, q], axis=1)
        return states

    @property
    def controls(self) -> np.ndarray:
        """(nstep, nu) open-loop controls: finger motors, hand_z and hand_rx servo targets."""
        return self._controls

    @property
    def nstep(self) -> int:
        return self.spec.total_steps


def build_model(
    obj: GraspObject,
    spec: SimulationSpec | None = None,
    *,
    decomposition: Decomposition | None = None,
    cache_dir=None,
    gripper: GripperDescription | None = None,
) -> GraspModel:
    """Compile the gripper-and-object model of ``obj`` (decomposing it if needed).

    ``gripper``: the description of ``spec.gripper`` (checked against ``spec.gripper_hash``); by default
    the spec's gripper is resolved among the built-ins (:data:`graspgrid.grippers.resolver.BUILTIN_GRIPPERS`).
    """
    spec = spec or SimulationSpec()
    gripper = spec.gripper_description(gripper)
    dec = decomposition or decompose(obj.mesh, spec.decomposition, cache_dir=cache_dir)
    xml = model_xml(obj, spec, gripper, dec)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as e:
        raise MeshError(f"MuJoCo cannot compile the object model: {e}") from e
    com = np.asarray(obj.mass_properties.center_of_mass, np.float64)
    return GraspModel(model=model, spec=spec, gripper=gripper, decomposition=dec, xml=xml, com=com)


# --------------------------------------------------------------------------- MJCF


def _f(*vals) -> str:
    return " ".join(repr(float(v)) for v in vals)


def _box_geom(box: Part, name: str, body_offset=(0.0, 0.0, 0.0)) -> str:
    """A hand geom for a gripper part: a box geom, or a mesh geom on the part's asset (:func:`_part_mesh_asset`)."""
    if isinstance(box, ConvexPart):
        return f'<geom name="{name}" type="mesh" mesh="{name}_mesh" pos="{_f(*(-np.asarray(body_offset)))}" class="hand"/>'
    c = np.asarray(box.center) - np.asarray(body_offset)
    return f'<geom name="{name}" type="box" pos="{_f(*c)}" size="{_f(*box.half_extents)}" class="hand"/>'


def _part_mesh_asset(part: ConvexPart, name: str) -> str:
    """The mesh asset of a convex gripper part (hand-frame vertices: the hand and finger bodies sit at the origin)."""
    v, f = part.mesh_arrays()
    return f'<mesh name="{name}_mesh" vertex="{_f(*v.ravel())}" face="{" ".join(str(int(x)) for x in f.ravel())}"/>'


def _hand_geoms(gripper: GripperDescription) -> tuple[list[str], list[str], dict[str, list[str]]]:
    """(mesh assets, palm geoms, finger geoms per side) of every collision part."""
    assets: list[str] = []
    named = [(b, f"palm{i}") for i, b in enumerate(gripper.palm)]
    sides: dict[str, list[str]] = {}
    for side in ("left", "right"):
        parts = gripper.finger_parts(side)
        names = [f"{side}_finger_geom"] + [f"{side}_link{i}" for i in range(1, len(parts))]
        named += list(zip(parts, names))
        sides[side] = [_box_geom(p, n) for p, n in zip(parts, names)]
    for part, name in named:
        if isinstance(part, ConvexPart):
            assets.append(_part_mesh_asset(part, name))
    return assets, [_box_geom(b, n) for b, n in named[: len(gripper.palm)]], sides


def _box_inertia(mass: float, half: np.ndarray) -> np.ndarray:
    a, b, c = 2 * np.asarray(half)
    return mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


def _object_inertial(obj: GraspObject, density: float) -> str:
    mp = obj.mass_properties
    s = density / mp.density
    mass = mp.mass * s
    I = np.asarray(mp.inertia) * s
    # keep the tensor positive definite after rounding (thin objects)
    I = 0.5 * (I + I.T)
    return (  # at the body origin: the body frame is the centre of mass (module docstring)
        f'<inertial pos="0 0 0" mass="{_f(mass)}" fullinertia="{_f(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])}"/>'
    )


@dataclass
class _Hand:
    """The gripper's part of the MJCF (fragments) and the effective inertias of the hand drives."""

    assets: list[str]
    defaults: str
    inertial: str  # the hand body's own inertial
    body: str  # geoms and finger bodies inside the hand body
    sections: str  # tendon / equality / contact sections
    motors: str
    finger_joints: tuple[str, str]
    touch: tuple[str, str]  # contact sensor attributes naming each finger
    m_lin: float  # [kg] along the approach axis
    I_ang: float  # [kg m^2] about the closing axis through the TCP


def _pad_geom(gripper: GripperDescription, side: str) -> str:
    """The pad of ``side`` as its own geom: visual and sensing only (it never collides; module docstring)."""
    pad = gripper.pad(side)
    return f'<geom name="{side}_pad" type="box" pos="{_f(*pad.center)}" size="{_f(*pad.half_extents)}" class="pad"/>'


def _prismatic_hand(spec: SimulationSpec, gripper: GripperDescription, solref: str, solimp: str) -> _Hand:
    """Palm body with two slide-jointed fingers coupled by an equality, each pushed by a motor."""
    damping = spec.grasp_force / spec.closing_speed
    palm_lo = np.min([b.lo for b in gripper.palm], axis=0)
    palm_hi = np.max([b.hi for b in gripper.palm], axis=0)
    palm_c = (palm_lo + palm_hi) / 2
    hand_I = _box_inertia(gripper.hand_mass, (palm_hi - palm_lo) / 2)
    fing_half = np.asarray(gripper.left_finger.half_extents)
    m_lin = spec.hand_armature_linear + gripper.hand_mass + 2 * gripper.finger_mass
    tcp = gripper.tcp_z
    r_palm = palm_c[1] ** 2 + (palm_c[2] - tcp) ** 2
    r_fing = gripper.left_finger.center[1] ** 2 + (gripper.left_finger.center[2] - tcp) ** 2
    I_ang = spec.hand_armature_angular + hand_I[0] + gripper.hand_mass * r_palm + 2 * gripper.finger_mass * r_fing
    travel = gripper.finger_travel
    part_assets, palm_list, finger_geoms = _hand_geoms(gripper)
    fingers = []
    for side, box, axis in (("left", gripper.left_finger, -1.0), ("right", gripper.right_finger, 1.0)):
        fI = _box_inertia(gripper.finger_mass, fing_half)
        fingers.append(
            f"""
      <body name="{side}_finger">
        <inertial pos="{_f(*box.center)}" mass="{gripper.finger_mass!r}" diaginertia="{_f(*fI)}"/>
        <joint name="{side}" type="slide" axis="{_f(axis, 0, 0)}" range="0 {travel!r}" limited="true"
               damping="{damping!r}" armature="{spec.finger_armature!r}"
               solreflimit="{solref}" solimplimit="{solimp}"/>
        {(chr(10) + "        ").join([*finger_geoms[side], _pad_geom(gripper, side)])}
      </body>"""
        )
    palm_geoms = "\n      ".join(palm_list)
    return _Hand(
        assets=part_assets,
        defaults="",
        inertial=f'<inertial pos="{_f(*palm_c)}" mass="{gripper.hand_mass!r}" diaginertia="{_f(*hand_I)}"/>',
        body=f"{palm_geoms}\n      {''.join(fingers)}",
        sections=f"""<equality>
    <joint joint1="right" joint2="left" polycoef="0 1 0 0 0" solref="{solref}" solimp="{solimp}"/>
  </equality>""",
        motors=f"""<motor name="left_motor" joint="left" gear="{spec.grasp_force!r}" ctrlrange="0 1"/>
    <motor name="right_motor" joint="right" gear="{spec.grasp_force!r}" ctrlrange="0 1"/>""",
        finger_joints=("left", "right"),
        touch=('body2="left_finger"', 'body2="right_finger"'),
        m_lin=m_lin,
        I_ang=I_ang,
    )


def _linkage_hand_parts(spec: SimulationSpec, gripper: GripperDescription) -> _Hand:
    """The gripper's own linkage (:mod:`~graspgrid.simulation.linkage`) inside a massless hand body."""
    from graspgrid.simulation.linkage import linkage_hand

    lk = linkage_hand(gripper, spec)
    return _Hand(
        assets=lk.assets,
        defaults=lk.defaults,
        # the linkage's bodies carry every mass; the hand body only holds the drive joints (a token inertia)
        inertial='<inertial pos="0 0 0" mass="1e-6" diaginertia="1e-12 1e-12 1e-12"/>',
        body=lk.bodies,
        sections=lk.sections,
        motors=lk.motors,
        finger_joints=lk.finger_joints,
        touch=(f'subtree2="{lk.touch_subtrees[0]}"', f'subtree2="{lk.touch_subtrees[1]}"'),
        m_lin=spec.hand_armature_linear + lk.mass,
        I_ang=spec.hand_armature_angular + lk.inertia_x,
    )


def model_xml(obj: GraspObject, spec: SimulationSpec, gripper: GripperDescription, dec: Decomposition) -> str:
    """The MJCF text of the model (see the module docstring)."""
    tc, dr = spec.solref_timeconst, spec.solref_dampratio
    solref = _f(tc, dr)
    solimp = _f(spec.solimp_dmin, spec.solimp_dmax, spec.solimp_width, 0.5, 2)
    hand = _prismatic_hand(spec, gripper, solref, solimp) if gripper.kinematics == "prismatic" else _linkage_hand_parts(spec, gripper)
    # Effective inertias of the hand drives, for the servo gains.
    w = 2 * math.pi * spec.hand_servo_frequency
    kp_lin, kv_lin = hand.m_lin * w * w, 2 * hand.m_lin * w
    kp_ang, kv_ang = hand.I_ang * w * w, 2 * hand.I_ang * w
    tcp = gripper.tcp_z

    meshes, geoms = list(hand.assets), []
    com = np.asarray(obj.mass_properties.center_of_mass, np.float64)
    for i, (v, f) in enumerate(dec.hulls):
        meshes.append(
            f'<mesh name="hull{i}" inertia="convex" vertex="{_f(*(v - com).ravel())}" face="{" ".join(str(int(x)) for x in f.ravel())}"/>'
        )
        geoms.append(f'<geom name="object_hull{i}" type="mesh" mesh="hull{i}" class="object"/>')

    fr = spec.friction
    lj, rj = hand.finger_joints
    return f"""<mujoco model="graspgrid_{gripper.name}_{obj.object_id}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{spec.timestep!r}" gravity="0 0 0" integrator="implicitfast" cone="{spec.cone}">
    <flag autoreset="disable"{"" if spec.multiccd else ' multiccd="disable"'}/>
  </option>
  <size memory="8M"/>
  <default>
    <geom friction="{fr!r} {spec.torsional_friction!r} {spec.rolling_friction!r}" condim="{spec.condim}" solref="{solref}" solimp="{solimp}"/>
    <default class="hand"><geom contype="1" conaffinity="2"/></default>
    <default class="object"><geom contype="2" conaffinity="1"/></default>
    <default class="pad"><geom contype="0" conaffinity="0" group="4" rgba="0.9 0.45 0.1 0.5"/></default>
    {hand.defaults}
  </default>
  <asset>
    {chr(10).join("    " + m for m in meshes).strip()}
  </asset>
  <worldbody>
    <body name="hand">
      {hand.inertial}
      <joint name="hand_z" type="slide" axis="0 0 1" armature="{spec.hand_armature_linear!r}"/>
      <joint name="hand_rx" type="hinge" axis="1 0 0" pos="0 0 {tcp!r}" armature="{spec.hand_armature_angular!r}"/>
      {hand.body}
    </body>
    <body name="object">
      <freejoint name="object"/>
      {_object_inertial(obj, spec.density)}
      {chr(10).join("      " + g for g in geoms).strip()}
    </body>
  </worldbody>
  {hand.sections}
  <actuator>
    {hand.motors}
    <general name="hand_z_servo" joint="hand_z" gainprm="{_f(kp_lin)}" biastype="affine" biasprm="{_f(0, -kp_lin, -kv_lin)}"/>
    <general name="hand_rx_servo" joint="hand_rx" gainprm="{_f(kp_ang)}" biastype="affine" biasprm="{_f(0, -kp_ang, -kv_ang)}"/>
  </actuator>
  <sensor>
    <clock name="clock"/>
    <framepos name="object_pos" objtype="body" objname="object" reftype="xbody" refname="hand"/>
    <framequat name="object_quat" objtype="body" objname="object" reftype="xbody" refname="hand"/>
    <jointpos name="left_q" joint="{lj}"/>
    <jointpos name="right_q" joint="{rj}"/>
    <contact name="touch_left" body1="object" {hand.touch[0]} data="found" num="1"/>
    <contact name="touch_right" body1="object" {hand.touch[1]} data="found" num="1"/>
    <framepos name="left_pad_pos" objtype="geom" objname="left_pad" reftype="xbody" refname="hand"/>
    <framepos name="right_pad_pos" objtype="geom" objname="right_pad" reftype="xbody" refname="hand"/>
  </sensor>
</mujoco>
"""


def _controls(spec: SimulationSpec, m: mujoco.MjModel) -> np.ndarray:
    """(nstep, 4) controls [finger, finger, hand_z target m, hand_rx target rad] per step."""
    n_close, n_lin, n_ang = spec.phase_steps
    n = n_close + n_lin + n_ang
    u = np.zeros((n, m.nu))
    u[:, 0] = u[:, 1] = 1.0  # fingers squeeze from the first step to the end
    dt = spec.timestep
    t_lin = np.arange(n_lin) * dt
    u[n_close : n_close + n_lin, 2] = 0.5 * spec.linear_shake_amplitude * (1 - np.cos(2 * math.pi * spec.linear_shake_frequency * t_lin))
    t_ang = np.arange(n_ang) * dt
    u[n_close + n_lin :, 3] = 0.5 * spec.angular_shake_amplitude * (1 - np.cos(2 * math.pi * spec.angular_shake_frequency * t_ang))
    return u
