"""The simulation spec: every number that decides a simulated grasp label, in one place.

A :class:`SimulationSpec` is stored with every result (``ChunkMeta.simulation_spec``),
and its :meth:`~SimulationSpec.content_hash` names the physics: two results with the
same hash came from the same model, protocol and decomposition settings, and the same
gripper geometry (``gripper_hash``, the gripper description's content hash, so two
grippers of one name but different parts never share a hash).

Protocol (times in seconds from the start of the episode; the hand frame is the
ACRONYM one: approach +z, fingers closing along ±x):

1. **open** — the hand is placed at the grasp pose with the fingers open (joint 0);
   the object is at rest. This is the initial state; it takes no time.
2. **close** (``close_duration``) — each finger is pushed closed by a constant force
   ``grasp_force`` [N] (the Panda's continuous grasp force, 70 N). A joint damper
   limits the free closing speed to ``closing_speed`` [m/s] per finger, like the
   Panda's speed-controlled closing; once the pads touch the object the damper is
   idle and the full force squeezes. The fingers are coupled (``q_left = q_right``,
   the Panda's single-motor mimic joint), so the first finger to touch a light object
   cannot push it out of the hand before the other finger arrives.
3. **linear shake** (``linear_shake_*``) — the hand translates along its approach
   axis: ``d(t) = A (1 - cos 2πft) / 2`` for ``cycles`` periods (peak displacement A,
   zero velocity at both ends, peak acceleration ``A/2 (2πf)^2``).
4. **angular shake** (``angular_shake_*``) — the hand rotates about its closing axis
   (the x axis through the pad centre, the TCP) with the same profile, A in radians.

The fingers keep squeezing through both shakes. Labels at the end: the object is in
the gripper when it touches both fingers. No gravity (the shakes are the test).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, fields
from functools import partial

from graspgrid import validate
from graspgrid.errors import SpecError
from graspgrid.grippers.description import DEFAULT_GRIPPER, GripperDescription
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver, gripper_ref_hash

SIM_SPEC_VERSION = 3
# Fields added in version 2, with the values that reproduce version 1's model. A version-1
# dict (stored with old results) has none of them; it is read with these values and written
# back without them, so it keeps the content hash it always had.
V2_FIELDS = {"condim": 3, "torsional_friction": 0.005, "rolling_friction": 0.0001, "multiccd": True}
# Fields added in version 3: the gripper's geometry hash. Version-1 and -2 dicts have none; they
# are read and written without it and keep their hashes (which name the gripper, not its geometry).
V3_FIELDS = ("gripper_hash",)
VERSIONS = (1, 2, SIM_SPEC_VERSION)


@dataclass(frozen=True)
class DecompositionSpec:
    """CoACD convex decomposition settings (part of the physics: they shape the object).

    MuJoCo collides each mesh geom as its convex hull, so a concave object is carried
    as a set of convex hulls. A mesh whose volume is within ``convex_tolerance`` of
    its convex hull's volume is used as its hull directly (no CoACD run).

    threshold : CoACD concavity threshold (smaller = more hulls, slower; CoACD default 0.05).
    max_convex_hull : cap on the number of hulls after merging (-1 = no cap).
    preprocess_mode : "auto" / "on" / "off" (manifold remeshing before cutting).
    preprocess_resolution : voxel resolution of that remeshing.
    resolution : sampling resolution of the concavity metric.
    mcts_nodes, mcts_iterations, mcts_max_depth : cutting-plane tree search effort.
    max_ch_vertex : maximum vertices per hull.
    seed : CoACD's random seed (its result is deterministic given the seed).
    convex_tolerance : relative volume gap under which the mesh counts as convex.
    """

    threshold: float = 0.05
    max_convex_hull: int = 32
    preprocess_mode: str = "auto"
    preprocess_resolution: int = 40
    resolution: int = 1000
    mcts_nodes: int = 20
    mcts_iterations: int = 60
    mcts_max_depth: int = 2
    max_ch_vertex: int = 64
    seed: int = 0
    convex_tolerance: float = 0.01

    def __post_init__(self) -> None:
        _check_range("threshold", self.threshold, 0.01, 1.0)
        if not (self.max_convex_hull == -1 or 1 <= self.max_convex_hull <= 256):
            raise SpecError(f"max_convex_hull must be -1 or in [1, 256], got {self.max_convex_hull}")
        if self.preprocess_mode not in ("auto", "on", "off"):
            raise SpecError(f"preprocess_mode must be auto/on/off, got {self.preprocess_mode!r}")
        _check_int("preprocess_resolution", self.preprocess_resolution, 10, 200)
        _check_int("resolution", self.resolution, 100, 10000)
        _check_int("mcts_nodes", self.mcts_nodes, 1, 100)
        _check_int("mcts_iterations", self.mcts_iterations, 10, 1000)
        _check_int("mcts_max_depth", self.mcts_max_depth, 1, 10)
        _check_int("max_ch_vertex", self.max_ch_vertex, 8, 1000)
        _check_int("seed", self.seed, 0, 2**31 - 1)
        _check_range("convex_tolerance", self.convex_tolerance, 0.0, 0.5)


@dataclass(frozen=True)
class SimulationSpec:
    """Model and protocol of the grasp simulation (units: s, m, rad, N, kg, Hz).

    Physics
    -------
    timestep : integration step [s] (implicitfast integrator).
    density : object density [kg/m^3] (ACRONYM: 150).
    friction : sliding friction coefficient of every contact (pads and object).
    cone : MuJoCo friction cone, "elliptic" (exact Coulomb cone; faster and closer to the
        half-timestep labels here than "pyramidal").
    condim : MuJoCo contact dimensionality: 3 (sliding friction), 4 (+ torsional friction
        about the contact normal), 6 (+ rolling friction).
    torsional_friction : torsional friction coefficient [m] (MuJoCo's second friction
        number: the torque about the normal is limited to it times the normal force); used
        when condim >= 4.
    rolling_friction : rolling friction coefficient [m]; used when condim = 6.
    multiccd : MuJoCo's multi-point convex collision (on by default in MuJoCo 4): a flat
        face pressed on a flat face yields several contacts over the patch, not one point.
    grasp_force : closing force of each finger [N].
    closing_speed : free closing speed of each finger [m/s] (force / joint damping).
    solref_timeconst : time constant [s] of contacts, finger joint limits and the finger
        coupling; MuJoCo's default (0.02 s) lets force-closed fingers push through a
        5 mm wall, 2-3 timesteps does not. Must be >= 2 * timestep. The default 6 ms (3 steps)
        agreed better with half-timestep runs than 4 ms (98.5 vs 97.5 % of mug labels).
    solref_dampratio : damping ratio of the same constraints.
    solimp_dmin, solimp_dmax, solimp_width : their impedance (MuJoCo solimp). MuJoCo's
        constraint stiffness scales with the constrained bodies' mass, so a 70 N squeeze on
        a 20 g object sinks millimetres into it at the default (0.9, 0.95); 0.99-0.995
        keeps penetration well under a millimetre.
    finger_armature : reflected inertia of each finger drive [kg] (the Panda's fingers are
        geared); it also stiffens the finger joint limits in MuJoCo's mass-scaled softness.
    hand_armature_linear, hand_armature_angular : reflected inertia [kg], [kg m^2] of the
        hand's drive (it stands in for the robot arm), so the object barely loads it.
    hand_servo_frequency : natural frequency [Hz] of the hand's position servos
        (critically damped).
    gripper : the gripper description: a built-in name or an uploaded gripper's id
        (resolved by a :class:`graspgrid.grippers.resolver.GripperResolver`).
    gripper_hash : that description's content hash (version 3). Left empty it is filled in
        from the gripper; given, it must match it (SpecError otherwise: the gripper's geometry
        is not the one the spec was made for). Copying a spec to another gripper means
        dropping it.

    Protocol (see the module docstring)
    -----------------------------------
    close_duration [s]; linear_shake_amplitude [m], linear_shake_frequency [Hz],
    linear_shake_cycles; angular_shake_amplitude [rad], angular_shake_frequency [Hz],
    angular_shake_cycles.

    Divergence (a grasp exceeding these is ``unstable``)
    ----------------------------------------------------
    max_linear_speed [m/s], max_angular_speed [rad/s] of the object relative to the hand.

    version : the spec version (:data:`SIM_SPEC_VERSION` for new specs; 1 for a stored
        version-1 spec, which has the contact model :data:`V2_FIELDS` and keeps its hash;
        2 for a stored version-2 spec, which has no ``gripper_hash`` and keeps its hash).
    """

    timestep: float = 0.002
    density: float = 150.0
    friction: float = 1.0
    cone: str = "elliptic"
    condim: int = 3
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001
    multiccd: bool = True
    grasp_force: float = 70.0
    closing_speed: float = 0.2
    solref_timeconst: float = 0.006
    solref_dampratio: float = 1.0
    solimp_dmin: float = 0.99
    solimp_dmax: float = 0.995
    solimp_width: float = 0.001
    finger_armature: float = 0.5
    hand_armature_linear: float = 5.0
    hand_armature_angular: float = 0.5
    hand_servo_frequency: float = 40.0
    gripper: str = DEFAULT_GRIPPER
    gripper_hash: str = ""
    close_duration: float = 0.3
    linear_shake_amplitude: float = 0.02
    linear_shake_frequency: float = 4.0
    linear_shake_cycles: int = 2
    angular_shake_amplitude: float = 0.4
    angular_shake_frequency: float = 4.0
    angular_shake_cycles: int = 2
    max_linear_speed: float = 50.0
    max_angular_speed: float = 1000.0
    decomposition: DecompositionSpec = field(default_factory=DecompositionSpec)
    version: int = SIM_SPEC_VERSION

    def __post_init__(self) -> None:
        if isinstance(self.decomposition, dict):  # from_dict convenience
            object.__setattr__(self, "decomposition", DecompositionSpec(**self.decomposition))
        _check_range("timestep", self.timestep, 1e-4, 0.01)
        _check_range("density", self.density, 1.0, 20000.0)
        _check_range("friction", self.friction, 0.05, 3.0)
        _check_range("grasp_force", self.grasp_force, 0.5, 1000.0)
        _check_range("closing_speed", self.closing_speed, 0.005, 2.0)
        _check_range("solref_timeconst", self.solref_timeconst, 2e-4, 0.1)
        if self.solref_timeconst < 2 * self.timestep - 1e-12:
            raise SpecError(f"solref_timeconst ({self.solref_timeconst} s) must be >= 2 * timestep ({2 * self.timestep} s)")
        _check_range("solref_dampratio", self.solref_dampratio, 0.1, 10.0)
        _check_range("solimp_dmin", self.solimp_dmin, 0.5, 0.9999)
        _check_range("solimp_dmax", self.solimp_dmax, self.solimp_dmin, 0.9999)
        _check_range("solimp_width", self.solimp_width, 1e-5, 0.05)
        _check_range("finger_armature", self.finger_armature, 0.0, 100.0)
        _check_range("hand_armature_linear", self.hand_armature_linear, 0.01, 1000.0)
        _check_range("hand_armature_angular", self.hand_armature_angular, 1e-4, 100.0)
        _check_range("hand_servo_frequency", self.hand_servo_frequency, 1.0, 500.0)
        if 2 * math.pi * self.hand_servo_frequency * self.timestep > 1.0:
            raise SpecError("hand_servo_frequency too high for the timestep (2π f dt must be <= 1)")
        _check_range("close_duration", self.close_duration, 0.01, 5.0)
        _check_range("linear_shake_amplitude", self.linear_shake_amplitude, 0.0, 0.2)
        _check_range("linear_shake_frequency", self.linear_shake_frequency, 0.1, 50.0)
        _check_int("linear_shake_cycles", self.linear_shake_cycles, 0, 50)
        _check_range("angular_shake_amplitude", self.angular_shake_amplitude, 0.0, math.pi / 2)
        _check_range("angular_shake_frequency", self.angular_shake_frequency, 0.1, 50.0)
        _check_int("angular_shake_cycles", self.angular_shake_cycles, 0, 50)
        _check_range("max_linear_speed", self.max_linear_speed, 0.1, 1e4)
        _check_range("max_angular_speed", self.max_angular_speed, 1.0, 1e5)
        if isinstance(self.condim, bool) or self.condim not in (3, 4, 6):
            raise SpecError(f"condim must be 3, 4 or 6, got {self.condim!r}")
        _check_range("torsional_friction", self.torsional_friction, 0.0, 0.1)
        _check_range("rolling_friction", self.rolling_friction, 0.0, 0.1)
        if not isinstance(self.multiccd, bool):
            raise SpecError(f"multiccd must be true or false, got {self.multiccd!r}")
        if isinstance(self.version, bool) or self.version not in VERSIONS:
            raise SpecError(f"simulation spec version {self.version!r} is not one of {VERSIONS}")
        if self.version == 1 and any(getattr(self, k) != v for k, v in V2_FIELDS.items()):
            raise SpecError(f"a version-1 simulation spec has the contact model {V2_FIELDS}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise SpecError(f"cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if not isinstance(self.gripper, str):
            raise SpecError(f"gripper must be a name, got {self.gripper!r}")
        self._check_gripper_hash()
        if self.total_steps > 20000:
            raise SpecError(f"the episode has {self.total_steps} steps; at most 20000 are allowed")

    def _check_gripper_hash(self) -> None:
        """Version 3: fill in ``gripper_hash`` from the gripper reference, or check the given one against it
        (:func:`graspgrid.grippers.resolver.gripper_ref_hash`: a built-in's hash or an uploaded gripper's id;
        nothing is looked up in a store)."""
        if not isinstance(self.gripper_hash, str):
            raise SpecError(f"gripper_hash must be a 16-hex-digit content hash, got {self.gripper_hash!r}")
        if self.version < 3:
            if self.gripper_hash:
                raise SpecError(f"a version-{self.version} simulation spec has no gripper_hash")
            return
        object.__setattr__(self, "gripper_hash", gripper_ref_hash(self.gripper, self.gripper_hash))

    def gripper_description(self, gripper: GripperDescription | GripperResolver | None = None) -> GripperDescription:
        """The description of this spec's gripper: ``gripper`` itself (a description, checked against
        ``gripper_hash``), or resolved by ``gripper`` (a resolver; default: the built-ins only)."""
        if isinstance(gripper, GripperDescription):
            if self.gripper_hash and gripper.content_hash() != self.gripper_hash:
                raise SpecError(
                    f"gripper_hash: the spec's gripper {self.gripper!r} has content hash {self.gripper_hash!r}, "
                    f"the description given has {gripper.content_hash()!r}"
                )
            return gripper
        return (gripper or BUILTIN_GRIPPERS).resolve(self.gripper, self.gripper_hash)

    # ------------------------------------------------------------------ derived

    @property
    def linear_shake_duration(self) -> float:
        return self.linear_shake_cycles / self.linear_shake_frequency

    @property
    def angular_shake_duration(self) -> float:
        return self.angular_shake_cycles / self.angular_shake_frequency

    @property
    def phase_steps(self) -> tuple[int, int, int]:
        """Steps of (close, linear shake, angular shake), each rounded to whole steps."""
        dt = self.timestep
        return (
            int(round(self.close_duration / dt)),
            int(round(self.linear_shake_duration / dt)),
            int(round(self.angular_shake_duration / dt)),
        )

    @property
    def total_steps(self) -> int:
        return sum(self.phase_steps)

    @property
    def duration(self) -> float:
        """Simulated seconds per grasp."""
        return self.total_steps * self.timestep

    def with_timestep(self, timestep: float) -> SimulationSpec:
        """The same spec at another timestep (e.g. half, for a convergence check).

        The constraint time constant is kept (same physics) unless the new step needs a
        larger one (``solref_timeconst >= 2 * timestep``).
        """
        d = self.to_dict()
        d["timestep"] = timestep
        if isinstance(timestep, (int, float)) and math.isfinite(timestep):
            d["solref_timeconst"] = max(self.solref_timeconst, 2 * timestep)
        return SimulationSpec.from_dict(d)

    # --------------------------------------------------------------- identity

    def to_dict(self) -> dict:
        d = asdict(self)
        if self.version == 1:
            for k in V2_FIELDS:
                d.pop(k)
        if self.version < 3:
            for k in V3_FIELDS:
                d.pop(k)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SimulationSpec:
        d = dict(d)
        version = d.get("version", SIM_SPEC_VERSION)
        if isinstance(version, bool) or version not in VERSIONS:
            raise SpecError(f"simulation spec version {version!r} is not one of {VERSIONS}")
        newer = sorted(set(d) & ((set(V2_FIELDS) if version == 1 else set()) | (set(V3_FIELDS) if version < 3 else set())))
        if newer:
            raise SpecError(f"a version-{version} simulation spec has no fields {newer}")
        if version == 1:
            d.update(V2_FIELDS)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise SpecError(f"unknown simulation spec fields: {unknown}")
        dec = d.pop("decomposition", None)
        if dec is not None:
            d["decomposition"] = dec if isinstance(dec, DecompositionSpec) else DecompositionSpec(**dec)
        try:
            return cls(**d)
        except TypeError as e:
            raise SpecError(f"bad simulation spec: {e}") from None

    def content_hash(self) -> str:
        """Stable 16-hex-digit hash of every field (version 3: the gripper's geometry hash among them)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


# The spec's fields are stored and hashed as given (an int stays an int): checked, never converted, and
# only Python numbers (a numpy scalar would not serialise).
_check_range = partial(validate.number, plain=True)
_check_int = partial(validate.integer, plain=True)


def build_sim_spec(d: dict | None) -> SimulationSpec | None:
    """A request's ``simulation`` object -> SimulationSpec (None stays None); SpecError if invalid.

    The controller validates a submitted dict with this (a bad one is HTTP 422); workers
    rebuild the spec from the same dict.
    """
    if d is None:
        return None
    if not isinstance(d, dict):
        raise SpecError(f"simulation spec must be an object of fields, got {type(d).__name__}")
    try:
        return SimulationSpec.from_dict(d)
    except SpecError:
        raise
    except (TypeError, ValueError, KeyError) as e:
        raise SpecError(f"invalid simulation spec: {e}") from None


def sim_spec_hash(d: dict | None) -> str:
    """The spec's content hash ("none" for no simulation): equal physics, equal key."""
    spec = build_sim_spec(d)
    return "none" if spec is None else spec.content_hash()
