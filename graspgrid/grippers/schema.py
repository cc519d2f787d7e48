"""The gripper file format (YAML), validated by pydantic, and its conversion to a GripperDescription.

A gripper file describes one parallel-jaw gripper in its *open* pose::

    format: graspgrid-gripper/1
    name: my_gripper                 # 1-64 of [A-Za-z0-9_-]
    scale: 1.0                       # file units -> metres (0.001 for millimetres)
    frame:                           # where the hand frame is, in file coordinates
      origin: [0, 0, 0]              #   hand base
      approach: [0, 0, 1]            #   approach axis (becomes +z)
      closing: [1, 0, 0]             #   from the right finger to the left one (becomes +x)
    tcp: [0, 0, 0.1034]              # tool centre point (must lie between the pads)
    parts:                           # convex collision parts, each a box, a mesh file or inline vertices
      - {name: palm, body: palm, box: {lo: [...], hi: [...]}}
      - {name: left_finger, body: left_finger, mesh: left.stl}        # path relative to this file
      - {name: right_finger, body: right_finger, vertices: [[x, y, z], ...]}   # convex hull of the points
    pads:                            # the contact faces, as boxes on a finger part's inner face
      left: {part: left_finger, lo: [...], hi: [...]}
      right: {part: right_finger, lo: [...], hi: [...]}
    kinematics: {type: prismatic, travel: 0.04}         # each finger's stroke [file units]
    # or {type: linkage, joints: [...], pad_path: [[x, y, z], ...]}  left pad centre, open -> closed
    max_opening: 0.08                # checked against the pads' distance (1 mm)
    grasp_force: 70                  # [N]
    closing_speed: 0.05              # [m/s], optional
    masses: {hand: 0.73, finger: 0.015}   # [kg]
    simulation: {model: generated}   # or {model: mjcf, mjcf: linkage.xml}: linkage fingers' bodies, joints,
                                     # tendon and equality constraints (no geometry; the parts go on the
                                     # MJCF bodies of their names), written in the hand frame

Unknown keys are errors. Every check that fails raises :class:`~graspgrid.errors.SpecError`
naming the field: fingers that overlap when open, a zero or negative opening, a mesh part
that is not closed or not convex, pads outside their finger, pads that are not mirror images.

Every number must be finite and physically plausible (a file that passes here is simulated
later, on workers, where a NaN or a 1e400 N force fails every job instead of the upload):
``scale`` in (0, 1000]; every coordinate (parts, pads, tcp, frame origin, pad path, mesh
vertices) under 1 m from zero once scaled, and ``max_opening`` and ``travel`` in (0, 1) m;
``grasp_force`` in (0, 10,000] N; ``closing_speed`` in (0, 10] m/s; masses in (0, 100] kg.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, cast

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from graspgrid.errors import MeshError, SpecError
from graspgrid.grippers.description import Box, ConvexPart, GripperDescription, Part
from graspgrid.objects.limits import check_gltf

FORMAT = "graspgrid-gripper/1"
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
NAME_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"
CONVEX_TOLERANCE = 1e-3  # a mesh part's volume must be within 0.1 % of its hull's
PAD_TOLERANCE = 1e-3  # m: a pad must lie within 1 mm of its finger's bounding box
MAX_VERTICES = 4096  # per part (inline or mesh)
# Physical bounds: a parallel-jaw gripper well beyond any real one still fits inside them.
MAX_LENGTH_M = 1.0  # |coordinate| and lengths after `scale` [m], exclusive
MAX_SCALE = 1000.0  # file units -> metres (1000 for kilometres: nothing larger makes sense)
MAX_GRASP_FORCE_N = 10_000.0
MAX_CLOSING_SPEED_M_S = 10.0
MAX_MASS_KG = 100.0
MAX_AXIS_COMPONENT = 1e6  # frame.approach / frame.closing are directions (normalized): only bounded
Axis = Annotated[list[Annotated[float, Field(ge=-MAX_AXIS_COMPONENT, le=MAX_AXIS_COMPONENT)]], Field(min_length=3, max_length=3)]
_BOUNDS_ERROR = "gripper_bounds"  # a PydanticCustomError type whose ctx names the field


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class BoxSpec(_Strict):
    lo: Vec3
    hi: Vec3


class PartSpec(_Strict):
    name: str = Field(pattern=NAME_PATTERN)
    body: Literal["palm", "left_finger", "right_finger"]
    box: BoxSpec | None = None
    mesh: str | None = Field(None, max_length=256)
    vertices: list[Vec3] | None = Field(None, min_length=4, max_length=MAX_VERTICES)


class FrameSpec(_Strict):
    origin: Vec3 = [0.0, 0.0, 0.0]
    approach: Axis = [0.0, 0.0, 1.0]
    closing: Axis = [1.0, 0.0, 0.0]


class PadSpec(_Strict):
    part: str
    lo: Vec3
    hi: Vec3


class PadsSpec(_Strict):
    left: PadSpec
    right: PadSpec


class PrismaticSpec(_Strict):
    type: Literal["prismatic"]
    travel: PositiveFloat


class LinkageSpec(_Strict):
    type: Literal["linkage"]
    joints: list[str] = Field(default_factory=list, max_length=32)
    pad_path: list[Vec3] = Field(min_length=2, max_length=1024)


class MassesSpec(_Strict):
    hand: float = Field(gt=0, le=MAX_MASS_KG)
    finger: float = Field(gt=0, le=MAX_MASS_KG)


class SimulationModelSpec(_Strict):
    model: Literal["generated", "mjcf"] = "generated"
    mjcf: str | None = None


class GripperFile(_Strict):
    format: Literal["graspgrid-gripper/1"]
    name: str = Field(pattern=NAME_PATTERN)
    description: str = ""
    source: str = ""
    scale: float = Field(1.0, gt=0, le=MAX_SCALE)
    frame: FrameSpec = FrameSpec()
    tcp: Vec3
    parts: list[PartSpec] = Field(min_length=2, max_length=64)
    pads: PadsSpec
    kinematics: Annotated[PrismaticSpec | LinkageSpec, Field(discriminator="type")]
    max_opening: PositiveFloat
    grasp_force: float = Field(gt=0, le=MAX_GRASP_FORCE_N)
    closing_speed: float | None = Field(None, gt=0, le=MAX_CLOSING_SPEED_M_S)
    masses: MassesSpec
    simulation: SimulationModelSpec = SimulationModelSpec()

    @model_validator(mode="after")
    def _lengths_under_a_metre(self) -> GripperFile:
        """Every coordinate and length, in metres after ``scale``, under :data:`MAX_LENGTH_M`."""
        for where, values in self._lengths():
            a = np.abs(np.asarray(values, dtype=np.float64))
            if a.size == 0 or float(a.max()) * self.scale < MAX_LENGTH_M:
                continue
            k = np.unravel_index(int(np.argmax(a)), a.shape)
            field = ".".join([where, *(str(int(i)) for i in k)])
            value = float(a[k])
            raise PydanticCustomError(
                _BOUNDS_ERROR,
                "{reason}",
                {
                    "field": field,
                    "reason": f"{value:.6g} file units × scale {self.scale:.6g} is {value * self.scale:.4g} m, "
                    f"not under the limit of {MAX_LENGTH_M:g} m",
                },
            )
        return self

    def _lengths(self):
        """(field, coordinates or length in file units) for every length in the file."""
        yield "frame.origin", self.frame.origin
        yield "tcp", self.tcp
        for i, p in enumerate(self.parts):
            if p.box is not None:
                yield f"parts.{i}.box.lo", p.box.lo
                yield f"parts.{i}.box.hi", p.box.hi
            if p.vertices is not None:
                yield f"parts.{i}.vertices", p.vertices
        for side in ("left", "right"):
            yield f"pads.{side}.lo", getattr(self.pads, side).lo
            yield f"pads.{side}.hi", getattr(self.pads, side).hi
        if isinstance(self.kinematics, PrismaticSpec):
            yield "kinematics.travel", self.kinematics.travel
        else:
            yield "kinematics.pad_path", self.kinematics.pad_path
        yield "max_opening", self.max_opening


def parse_gripper_file(data: object) -> GripperFile:
    """The validated file contents of ``data`` (a parsed YAML mapping); SpecError naming the field."""
    try:
        return GripperFile.model_validate(data)
    except ValidationError as e:
        first = e.errors()[0]
        # a bounds error names its field itself (the model validator's location is the whole file)
        field = first.get("ctx", {}).get("field") if first["type"] == _BOUNDS_ERROR else None
        where = field or ".".join(str(x) for x in first["loc"]) or "(file)"
        raise SpecError(f"gripper file: {where}: {first['msg']}") from None


class _Frame:
    """File coordinates -> hand frame: x_h = scale * R (x_f - origin)."""

    def __init__(self, f: FrameSpec, scale: float):
        ez, ex = np.asarray(f.approach, float), np.asarray(f.closing, float)
        if np.linalg.norm(ez) < 1e-12 or np.linalg.norm(ex) < 1e-12:
            raise SpecError("gripper file: frame: approach and closing must be non-zero vectors")
        ez, ex = ez / np.linalg.norm(ez), ex / np.linalg.norm(ex)
        if abs(ez @ ex) > 1e-6:
            raise SpecError("gripper file: frame: approach and closing must be perpendicular")
        self.R = np.vstack([ex, np.cross(ez, ex), ez])  # rows: the hand axes in file coordinates
        self.origin, self.scale = np.asarray(f.origin, float), float(scale)
        # a signed permutation keeps boxes axis-aligned
        self.keeps_boxes = bool(np.allclose(np.abs(self.R), np.round(np.abs(self.R)), atol=1e-12))

    def points(self, p) -> np.ndarray:
        return self.scale * (np.asarray(p, float).reshape(-1, 3) - self.origin) @ self.R.T

    def box(self, name: str, lo, hi) -> Part:
        c = self.points(np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T)
        if self.keeps_boxes:
            return Box.from_bounds(name, tuple(np.round(c.min(0), 12)), tuple(np.round(c.max(0), 12)))
        return ConvexPart.from_points(name, c)


def _mesh_part(spec: PartSpec, base_dir: Path | None, meshes: dict[str, bytes] | None, frame: _Frame) -> ConvexPart:
    import io

    import trimesh

    where = f"parts.{spec.name}.mesh"
    name = spec.mesh or ""
    if meshes is not None and name in meshes:
        data, ext = meshes[name], Path(name).suffix.lstrip(".").lower()
    else:
        if base_dir is None:
            raise SpecError(f"gripper file: {where}: mesh {name!r} was not supplied")
        path = (base_dir / name).resolve()
        if not path.is_file():
            raise SpecError(f"gripper file: {where}: no mesh file {str(path)!r}")
        data, ext = path.read_bytes(), path.suffix.lstrip(".").lower()
    if ext in ("glb", "gltf"):
        try:
            check_gltf(data, ext)  # bound the scene graph's expansion before trimesh builds it
        except MeshError as e:
            raise SpecError(f"gripper file: {where}: {e}") from None
    try:
        m = cast(trimesh.Trimesh, trimesh.load(io.BytesIO(data), file_type=ext, force="mesh", process=True))
    except Exception as e:  # trimesh raises many types for bad files
        raise SpecError(f"gripper file: {where}: unreadable mesh ({e.__class__.__name__}: {e})") from None
    if len(m.faces) == 0 or len(m.vertices) > 4 * MAX_VERTICES:
        raise SpecError(f"gripper file: {where}: a part mesh needs 1..{4 * MAX_VERTICES} vertices")
    v = np.asarray(m.vertices, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise SpecError(f"gripper file: {where}: the part mesh has non-finite (NaN/inf) vertex coordinates")
    if float(np.abs(v).max()) * frame.scale >= MAX_LENGTH_M:
        raise SpecError(
            f"gripper file: {where}: a vertex {float(np.abs(v).max()) * frame.scale:.4g} m from zero (after scale), "
            f"not under the limit of {MAX_LENGTH_M:g} m"
        )
    if not m.is_watertight:
        raise SpecError(f"gripper file: {where}: the part mesh is not closed (watertight)")
    hull_volume = float(m.convex_hull.volume)
    if hull_volume <= 0 or abs(abs(float(m.volume)) - hull_volume) > CONVEX_TOLERANCE * hull_volume:
        raise SpecError(
            f"gripper file: {where}: the part mesh is not convex (volume {abs(m.volume):.3e} vs hull {hull_volume:.3e}); "
            "split it into convex parts"
        )
    return ConvexPart.from_points(spec.name, frame.points(m.vertices))


def _part(spec: PartSpec, base_dir, meshes, frame: _Frame) -> Part:
    given = [k for k in ("box", "mesh", "vertices") if getattr(spec, k) is not None]
    if len(given) != 1:
        raise SpecError(f"gripper file: parts.{spec.name}: give exactly one of box, mesh, vertices (got {given or 'none'})")
    try:
        if spec.box is not None:
            return frame.box(spec.name, spec.box.lo, spec.box.hi)
        if spec.vertices is not None:
            return ConvexPart.from_points(spec.name, frame.points(spec.vertices))
    except ValueError as e:
        raise SpecError(f"gripper file: parts.{spec.name}: {e}") from None
    return _mesh_part(spec, base_dir, meshes, frame)


def _overlap(a: Part, b: Part) -> bool:
    """Do two parts share interior points? (FCL on their convex shapes; bounding boxes first.)"""
    import fcl

    if np.any(np.minimum(a.hi, b.hi) - np.maximum(a.lo, b.lo) <= 0):
        return False
    cos = []
    for p in (a, b):
        v, f = p.mesh_arrays()
        shape = fcl.Convex(v, len(f), np.hstack([np.full((len(f), 1), 3), f]).ravel())
        cos.append(fcl.CollisionObject(shape, fcl.Transform()))
    return fcl.collide(cos[0], cos[1], fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def build_description(f: GripperFile, base_dir: Path | None = None, meshes: dict[str, bytes] | None = None) -> GripperDescription:
    """The GripperDescription of a validated file; mesh paths relative to ``base_dir`` or from ``meshes``."""
    frame = _Frame(f.frame, f.scale)
    names = [p.name for p in f.parts]
    if len(set(names)) != len(names):
        raise SpecError("gripper file: parts: part names must be unique")
    built = {p.name: _part(p, base_dir, meshes, frame) for p in f.parts}
    body = {p.name: p.body for p in f.parts}
    sides = {}
    for side in ("left", "right"):
        pad = getattr(f.pads, side)
        if body.get(pad.part) != f"{side}_finger":
            raise SpecError(f"gripper file: pads.{side}.part: {pad.part!r} is not a part of body {side}_finger")
        sides[side] = (built[pad.part], frame.box(f"{side}_pad", pad.lo, pad.hi))
    left, right = (b.name for b, _ in sides.values())
    palm = tuple(built[n] for n in names if body[n] == "palm")
    left_links = tuple(built[n] for n in names if body[n] == "left_finger" and n != left)
    right_links = tuple(built[n] for n in names if body[n] == "right_finger" and n != right)

    for side, (part, pad) in sides.items():
        if (pad.lo[0] + pad.hi[0]) / 2 * (1 if side == "left" else -1) <= 0:
            raise SpecError(f"gripper file: pads.{side}: the {side} pad must lie at {'+' if side == 'left' else '-'}x (the closing axis)")
        if np.any(pad.lo < part.lo - PAD_TOLERANCE) or np.any(pad.hi > part.hi + PAD_TOLERANCE):
            raise SpecError(f"gripper file: pads.{side}: the pad lies outside its finger part {part.name!r}")
    (lp, lpad), (rp, rpad) = sides["left"], sides["right"]
    if not (np.allclose(lpad.lo[1:], rpad.lo[1:], atol=1e-6) and np.allclose(lpad.hi[1:], rpad.hi[1:], atol=1e-6)):
        raise SpecError("gripper file: pads: the two pads must be mirror images (the same y and z ranges in the hand frame)")
    for a in (lp, *left_links):
        for b in (rp, *right_links):
            if _overlap(a, b):
                raise SpecError(f"gripper file: parts: fingers overlap when open ({a.name!r} and {b.name!r})")
    opening = float(lp.lo[0] - rp.hi[0])
    if opening <= 0:
        raise SpecError(f"gripper file: max_opening: the open fingers leave no gap between the pad parts ({opening:.4g} m)")
    if abs(opening - f.scale * f.max_opening) > 1e-3:
        raise SpecError(f"gripper file: max_opening: {f.scale * f.max_opening:.4g} m stated, the pad parts are {opening:.4g} m apart")
    pad_y = (float(lpad.lo[1]), float(lpad.hi[1]))
    pad_z = (float(lpad.lo[2]), float(lpad.hi[2]))
    tcp = frame.points(f.tcp)[0]
    if (
        abs(tcp[0]) > opening / 2
        or not (pad_y[0] - 1e-3 <= tcp[1] <= pad_y[1] + 1e-3)
        or not (pad_z[0] - 1e-3 <= tcp[2] <= pad_z[1] + 1e-3)
    ):
        raise SpecError(f"gripper file: tcp: {tcp.round(5).tolist()} (hand frame) does not lie between the pads")

    swept: Box | None = None
    path: tuple[tuple[float, float, float], ...] = ()
    if isinstance(f.kinematics, PrismaticSpec):
        travel = f.scale * f.kinematics.travel
    else:
        centres = frame.points(f.kinematics.pad_path)
        shift = centres - centres[0]
        mirrored = shift * [-1.0, 1.0, 1.0]  # the right pad moves as the left one's mirror image in x
        lo = np.minimum((lpad.lo + shift).min(0), (rpad.lo + mirrored).min(0))
        hi = np.maximum((lpad.hi + shift).max(0), (rpad.hi + mirrored).max(0))
        swept = Box.from_bounds("closing_region", tuple(lo), tuple(hi))
        travel = float(abs(shift[-1, 0]))
        path = tuple((float(x), float(y), float(z)) for x, y, z in centres)
    mjcf = _simulation_mjcf(f, base_dir, meshes)
    return GripperDescription(
        name=f.name,
        palm=palm,
        left_finger=lp,
        right_finger=rp,
        pad_y=pad_y,
        pad_z=pad_z,
        finger_travel=float(travel),
        max_grasp_force=float(f.grasp_force),
        hand_mass=float(f.masses.hand),
        finger_mass=float(f.masses.finger),
        notes=(f.description + (" Source: " + f.source if f.source else "")).strip(),
        left_links=left_links,
        right_links=right_links,
        kinematics=f.kinematics.type,
        closing_speed=float(f.closing_speed or 0.0),
        swept_region=swept,
        pad_path=path,
        simulation_mjcf=mjcf,
    )


MAX_MJCF_BYTES = 1_000_000


def _simulation_mjcf(f: GripperFile, base_dir: Path | None, meshes: dict[str, bytes] | None) -> str:
    """The text of the linkage MJCF that ``simulation.mjcf`` names ('' for a generated model)."""
    sim = f.simulation
    if sim.model == "generated":
        if sim.mjcf is not None:
            raise SpecError("gripper file: simulation.mjcf: given with model 'generated' (use model: mjcf)")
        return ""
    if not isinstance(f.kinematics, LinkageSpec):
        raise SpecError("gripper file: simulation.model: an MJCF model is for linkage fingers (prismatic ones are generated)")
    name = sim.mjcf or ""
    if not name:
        raise SpecError("gripper file: simulation.mjcf: model 'mjcf' needs the MJCF file's name")
    if meshes is not None and name in meshes:
        data = meshes[name]
    else:
        path = None if base_dir is None else (base_dir / name).resolve()
        if path is None or not path.is_file():
            raise SpecError(f"gripper file: simulation.mjcf: no MJCF file {name!r}")
        data = path.read_bytes()
    if len(data) > MAX_MJCF_BYTES:
        raise SpecError(f"gripper file: simulation.mjcf: larger than {MAX_MJCF_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError("gripper file: simulation.mjcf: not UTF-8 text") from None
