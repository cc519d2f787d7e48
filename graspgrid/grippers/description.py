"""The one description of the parallel-jaw gripper.

Both the collision filter (:mod:`graspgrid.filtering.exact`) and the MuJoCo model are built
from :class:`GripperDescription`, so the two cannot disagree about where the
gripper is.

Frame (ACRONYM / graspsampling-py / contact_graspnet convention): origin at the
hand base (the flange), approach along +z, fingers closing along ±x, the left
finger at +x. All numbers are metres, in this hand frame. The franka_description /
MuJoCo-menagerie ``panda_hand`` frame is this one rotated -90° about z (fingers
along ±y there).

Collision parts
---------------
Every solid part (fingers in their open pose) is either an axis-aligned :class:`Box` or a
:class:`ConvexPart` (a convex polytope given by its hull vertices and outward triangles).
Grippers are data: :mod:`graspgrid.grippers` reads gripper files (YAML) and ships the
built-ins (:mod:`graspgrid.grippers.builtins`: ``franka_panda``: the three convex parts of ACRONYM's collision mesh;
``franka_panda_boxes``: the boxes below; ``robotiq_2f85``; ``umi_gripper``).

Geometry of the box Panda (``franka_panda_boxes``)
--------------------------------------------------
Boxes are conservative bounding boxes of the ACRONYM collision mesh parts
(``franka_gripper_collision_mesh.stl``): the finger boxes enclose the slightly
tapered ACRONYM fingers (≤ 2.2 mm of taper at the tip), and the palm box encloses
the rounded hand body.

* palm:    x ∈ [-0.1004, 0.1040], y ∈ [-0.0316, 0.0316], z ∈ [-0.0259, 0.0660]
* fingers: |x| ∈ [0.0399, 0.0664] when open, y ∈ [-0.0105, 0.0105], z ∈ [0.0585, 0.1122]
* pads:    the inner face of each finger over y ∈ [-0.0089, 0.0089],
           z ∈ [0.0945, 0.1122] (pad centre at z = 0.1034, the Panda TCP)

Each finger travels 0–0.04 m along x (prismatic), so the pads are 0.0798 m apart
when open (the Panda's 0.08 m maximum opening) and touch at full closure.

The *closing region* is the volume swept by the pads when the fingers close: the
box between the two open pads, x ∈ [-0.0399, 0.0399] and the pads' y, z ranges.
A grasp is only worth simulating if object volume lies inside it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from graspgrid.errors import SpecError

DEFAULT_GRIPPER = "franka_panda"  # the gripper a spec names when it names none (the paper's)


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the hand frame. ``center`` and ``half_extents`` in metres."""

    name: str
    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]

    @classmethod
    def from_bounds(cls, name: str, lo: tuple[float, float, float], hi: tuple[float, float, float]) -> Box:
        lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
        if np.any(hi_a <= lo_a):
            raise ValueError(f"box {name!r}: upper bounds {hi} must exceed lower bounds {lo}")
        c = tuple(float(v) for v in np.round((lo_a + hi_a) / 2, 12))
        h = tuple(float(v) for v in np.round((hi_a - lo_a) / 2, 12))
        return cls(name, c, h)  # type: ignore[arg-type]

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.center) - np.asarray(self.half_extents)

    @property
    def hi(self) -> np.ndarray:
        return np.asarray(self.center) + np.asarray(self.half_extents)

    @property
    def size(self) -> np.ndarray:
        """Full edge lengths (3,) [m]."""
        return 2 * np.asarray(self.half_extents)

    def corners(self) -> np.ndarray:
        """(8,3) corner points [m] in the hand frame."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return np.asarray(self.center) + signs * np.asarray(self.half_extents)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which hand-frame points (N,3) lie in the closed box."""
        p = np.asarray(points, float)
        return np.all((p >= self.lo) & (p <= self.hi), axis=-1)

    @property
    def bounding_radius(self) -> float:
        """Radius [m] of the smallest ball about ``center`` holding the box."""
        return float(np.linalg.norm(self.half_extents))

    def inner_boxes(self) -> list[Box]:
        """Axis-aligned boxes inside the part: the box itself."""
        return [self]

    def cover_boxes(self) -> list[Box]:
        """Axis-aligned boxes whose union holds the part: the box itself."""
        return [self]

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (6,3) unit outward normals, b (6,)): the box is {x : A x <= b}."""
        A = np.vstack([np.eye(3), -np.eye(3)])
        return A, np.concatenate([self.hi, -self.lo])

    def mesh_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (8,3) [m], outward triangles (12,3)) of the box."""
        import trimesh

        m = trimesh.creation.box(bounds=[self.lo, self.hi])
        return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


@dataclass(frozen=True)
class ConvexPart:
    """A convex polytope in the hand frame: hull ``vertices`` (V,3) [m] and outward ``faces`` (F,3).

    ``center`` is the mean of the vertices, a point inside the part: the filters' reference
    point (FCL transforms, and the containment test of a part wholly inside the object).
    ``lo``/``hi`` are its axis-aligned bounding box.
    """

    name: str
    vertices: tuple[tuple[float, float, float], ...]
    faces: tuple[tuple[int, int, int], ...]

    @classmethod
    def from_points(cls, name: str, points: np.ndarray, decimals: int = 7) -> ConvexPart:
        """The convex hull of ``points`` (N,3) [m], rounded to ``decimals`` (default 0.1 µm)."""
        from scipy.spatial import ConvexHull, QhullError

        pts = np.round(np.asarray(points, np.float64).reshape(-1, 3), decimals)
        try:
            hull = ConvexHull(pts)
        except (QhullError, ValueError) as e:
            raise ValueError(f"part {name!r}: its points span no volume ({e.__class__.__name__})") from None
        v = pts[hull.vertices]
        remap = {int(old): new for new, old in enumerate(hull.vertices)}
        faces = []
        for simplex, eq in zip(hull.simplices, hull.equations):
            a, b, c = (remap[int(i)] for i in simplex)
            if np.dot(np.cross(v[b] - v[a], v[c] - v[a]), eq[:3]) < 0:  # wind outward
                b, c = c, b
            faces.append((a, b, c))
        return cls(name, tuple((float(x), float(y), float(z)) for x, y, z in v), tuple(faces))

    @cached_property
    def _v(self) -> np.ndarray:
        return np.asarray(self.vertices, np.float64)

    @property
    def lo(self) -> np.ndarray:
        return self._v.min(axis=0)

    @property
    def hi(self) -> np.ndarray:
        return self._v.max(axis=0)

    @property
    def size(self) -> np.ndarray:
        """Full edge lengths (3,) of the bounding box [m]."""
        return self.hi - self.lo

    @property
    def center(self) -> tuple[float, float, float]:
        c = self._v.mean(axis=0)
        return (float(c[0]), float(c[1]), float(c[2]))

    @property
    def half_extents(self) -> tuple[float, float, float]:
        """Half edge lengths of the bounding box [m] (the box is centred on (lo + hi) / 2, not ``center``)."""
        h = self.size / 2
        return (float(h[0]), float(h[1]), float(h[2]))

    @property
    def bounding_radius(self) -> float:
        """Radius [m] of a ball about ``center`` holding the part."""
        return float(np.linalg.norm(self._v - np.asarray(self.center), axis=1).max())

    def corners(self) -> np.ndarray:
        """(8,3) corners of the bounding box [m]."""
        return Box.from_bounds(self.name, tuple(self.lo), tuple(self.hi)).corners()

    @cached_property
    def _halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        from scipy.spatial import ConvexHull

        eq = ConvexHull(self._v).equations  # (F,4): n . x + d <= 0 inside, |n| = 1
        return np.ascontiguousarray(eq[:, :3]), -eq[:, 3]

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (F,3) unit outward normals, b (F,)): the part is {x : A x <= b}."""
        return self._halfspaces

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which hand-frame points (N,3) lie in the closed polytope (1e-12 m rounding slack)."""
        A, b = self._halfspaces
        p = np.asarray(points, float).reshape(-1, 3)
        return np.all(p @ A.T <= b + 1e-12, axis=-1)

    @cached_property
    def _slabs(self) -> tuple[list[Box], list[Box]]:
        return _slab_boxes(self._v, *self._halfspaces, self.name, SLABS)

    def inner_boxes(self) -> list[Box]:
        """Axis-aligned boxes inside the part, one per slab along its longest axis (LPs over the halfspaces)."""
        return self._slabs[0]

    def cover_boxes(self) -> list[Box]:
        """Axis-aligned boxes whose union holds the part: its bounding box per slab."""
        return self._slabs[1]

    def mesh_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (V,3) [m], outward triangles (F,3))."""
        return self._v.copy(), np.asarray(self.faces, np.int64)

    @property
    def volume(self) -> float:
        v, f = self._v, np.asarray(self.faces)
        return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


Part = Box | ConvexPart


SLABS = 4  # convex parts are certified by boxes over this many slabs along their longest axis


def _lp(c, A, b, bounds):
    from scipy.optimize import linprog

    res = linprog(c=c, A_ub=A, b_ub=b, bounds=bounds, method="highs")
    return res.x if res.success else None


def _inscribed_box(v: np.ndarray, A: np.ndarray, b: np.ndarray, name: str, lo_in=None, hi_in=None) -> Box | None:
    """An axis-aligned box inside {x : A x <= b} (and inside [lo_in, hi_in] where given): the largest
    scaled copy of that range's box (LP in centre and scale), then grown along each axis as far as the
    halfspaces allow (LP in lo, hi), shrunk by 1 µm against the solver's tolerance; None if none fits."""
    lo_r = v.min(0) if lo_in is None else np.asarray(lo_in, float)
    hi_r = v.max(0) if hi_in is None else np.asarray(hi_in, float)
    A = np.vstack([A, np.eye(3), -np.eye(3)])
    b = np.concatenate([b, hi_r, -lo_r])
    H = (hi_r - lo_r) / 2
    x = _lp([0, 0, 0, -1.0], np.hstack([A, (np.abs(A) @ H)[:, None]]), b, [(None, None)] * 3 + [(0, 1)])
    if x is None or x[3] <= 1e-6:
        return None
    lo0, hi0 = x[:3] - x[3] * H, x[:3] + x[3] * H
    Ap, An = np.maximum(A, 0), np.maximum(-A, 0)  # max over the box of A_i x = A+ hi - A- lo
    w = 1.0 / np.maximum(H, 1e-9)
    x2 = _lp(np.concatenate([w, -w]), np.hstack([-An, Ap]), b, [(None, t) for t in lo0] + [(t, None) for t in hi0])
    lo, hi = (x2[:3], x2[3:]) if x2 is not None else (lo0, hi0)
    lo, hi = lo + 1e-6, hi - 1e-6
    if np.any(hi - lo <= 1e-6) or not np.all(Ap @ hi - An @ lo <= b):
        return None
    return Box.from_bounds(f"{name}_inscribed", tuple(lo), tuple(hi))


def _slab_boxes(v: np.ndarray, A: np.ndarray, b: np.ndarray, name: str, k: int) -> tuple[list[Box], list[Box]]:
    """(inner, cover): per slab of the bounding box along its longest axis, a box inside the polytope
    (if one fits) and the bounding box of the polytope's part in the slab (LPs); the cover boxes'
    union holds the polytope."""
    lo, hi = v.min(0), v.max(0)
    ax = int(np.argmax(hi - lo))
    cuts = np.linspace(lo[ax], hi[ax], k + 1)
    inner, cover = [], []
    for i in range(k):
        slo, shi = lo.copy(), hi.copy()
        slo[ax], shi[ax] = cuts[i], cuts[i + 1]
        box = _inscribed_box(v, A, b, f"{name}_{i}", slo, shi)
        if box is not None:
            inner.append(box)
        As = np.vstack([A, np.eye(3)[ax], -np.eye(3)[ax]])
        bs = np.concatenate([b, [shi[ax], -slo[ax]]])
        ext = []
        for j in range(6):
            c = np.zeros(3)
            c[j % 3] = 1.0 if j < 3 else -1.0
            x = _lp(c, As, bs, [(None, None)] * 3)
            ext.append(lo[j % 3] if j < 3 else hi[j % 3]) if x is None else ext.append(x[j % 3])
        # grown by 1 µm against the solver's tolerance (the slab faces by 1 nm, past Box's 1e-12 m rounding)
        clo, chi = np.asarray(ext[:3]) - 1e-6, np.asarray(ext[3:]) + 1e-6
        clo[ax], chi[ax] = slo[ax] - 1e-9, shi[ax] + 1e-9
        cover.append(Box.from_bounds(f"{name}_cover{i}", tuple(clo), tuple(chi)))
    return inner, cover


KINEMATICS = ("prismatic", "linkage")


@dataclass(frozen=True)
class GripperDescription:
    """A parallel-jaw gripper: a static palm, two fingers, pads, in the ACRONYM hand frame.

    The fingers are described *open*. ``left_finger`` / ``right_finger`` are the parts that
    carry the pads (their inner faces, x = ``left_finger.lo[0]`` / ``right_finger.hi[0]``, over
    ``pad_y`` x ``pad_z``); ``left_links`` / ``right_links`` are further convex parts that move
    with each finger (linkage members). Prismatic fingers (``kinematics = "prismatic"``): finger
    ``i`` moves by ``-sign_i * q`` along x as it closes by ``q`` in [0, ``finger_travel``].
    Linkage fingers (``"linkage"``): the pads move on a path (``pad_path``, left pad centre
    positions (K,3) [m] from open to closed); ``swept_region`` is then the bounding box of the
    swept pads and is the closing region.
    """

    name: str
    palm: tuple[Part, ...]
    left_finger: Part
    right_finger: Part
    pad_y: tuple[float, float]  # pad extent across the closing direction [m]
    pad_z: tuple[float, float]  # pad extent along the approach axis [m]
    finger_travel: float  # joint range of each finger [m], 0 = open ... travel = closed
    max_grasp_force: float  # [N], continuous grasp force for the force-limited closing
    hand_mass: float  # [kg], palm (hand) body
    finger_mass: float  # [kg], each finger
    notes: str = field(default="", compare=False)
    left_links: tuple[Part, ...] = ()
    right_links: tuple[Part, ...] = ()
    kinematics: str = "prismatic"
    closing_speed: float = 0.0  # [m/s] of each pad when closing; 0 = not stated (the simulation spec decides)
    swept_region: Box | None = None  # linkage fingers: the bounding box of the pads along their path
    pad_path: tuple[tuple[float, float, float], ...] = ()  # linkage fingers: left pad centre, open -> closed [m]
    # linkage fingers: the MJCF text of the linkage (bodies, joints, tendon, equality constraints, no geometry) that
    # the simulation puts the convex parts on (gripper file ``simulation: {model: mjcf}``); not part of the hash
    simulation_mjcf: str = field(default="", compare=False, repr=False)

    # ----------------------------------------------------------------- derived

    @property
    def max_opening(self) -> float:
        """Distance between the pads when open [m]."""
        return float(self.left_finger.lo[0] - self.right_finger.hi[0])

    @property
    def tcp_z(self) -> float:
        """Approach-axis position of the pad centres (the tool centre point) [m]."""
        return float(sum(self.pad_z) / 2)

    @property
    def fingertip_z(self) -> float:
        return float(max(self.left_finger.hi[2], self.right_finger.hi[2]))

    @property
    def collision_parts(self) -> tuple[Part, ...]:
        """Every solid part of the open gripper, in the hand frame."""
        return (*self.palm, self.left_finger, *self.left_links, self.right_finger, *self.right_links)

    @property
    def closing_region(self) -> Box:
        """The region the pads sweep when the fingers close: the box between the open pads
        (prismatic fingers) or the bounding box of the swept pads (linkage fingers)."""
        if self.swept_region is not None:
            return self.swept_region
        return Box.from_bounds(
            "closing_region",
            (float(self.right_finger.hi[0]), self.pad_y[0], self.pad_z[0]),
            (float(self.left_finger.lo[0]), self.pad_y[1], self.pad_z[1]),
        )

    def pad(self, side: str) -> Box:
        """The pad of the 'left' (+x) or 'right' (-x) finger as a 1 mm thick box on its inner face."""
        f = self.left_finger if side == "left" else self.right_finger
        x_in = float(f.lo[0]) if side == "left" else float(f.hi[0])
        t = 0.001 if side == "left" else -0.001
        lo_x, hi_x = sorted((x_in, x_in + t))
        return Box.from_bounds(f"{side}_pad", (lo_x, self.pad_y[0], self.pad_z[0]), (hi_x, self.pad_y[1], self.pad_z[1]))

    def finger_parts(self, side: str) -> tuple[Part, ...]:
        """The parts that move with the 'left' or 'right' finger (the pad carrier first)."""
        return (self.left_finger, *self.left_links) if side == "left" else (self.right_finger, *self.right_links)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("notes")
        d.pop("simulation_mjcf")
        return d

    def content_hash(self) -> str:
        """Stable 16-hex-digit hash of the geometry and limits (not of ``notes``); computed once per description."""
        cached = self.__dict__.get("_content_hash")
        if cached is None:
            d = self.to_dict()
            if self.simulation_mjcf:
                # a linkage hand's MJCF is physics too: two hands that differ only there must not share results
                d["simulation_mjcf_sha256"] = hashlib.sha256(self.simulation_mjcf.encode()).hexdigest()
            blob = json.dumps(d, sort_keys=True, separators=(",", ":")).encode()
            cached = hashlib.sha256(blob).hexdigest()[:16]
            object.__setattr__(self, "_content_hash", cached)  # not a field: asdict, eq and hash ignore it
        return cached


def franka_panda_boxes() -> GripperDescription:
    """The Franka Emika Panda hand as three bounding boxes, in the ACRONYM hand frame (module docstring)."""
    return GripperDescription(
        name="franka_panda_boxes",
        palm=(Box.from_bounds("palm", (-0.1004, -0.0316, -0.0259), (0.1040, 0.0316, 0.0660)),),
        left_finger=Box.from_bounds("left_finger", (0.0399, -0.0105, 0.0585), (0.0664, 0.0105, 0.1122)),
        right_finger=Box.from_bounds("right_finger", (-0.0664, -0.0105, 0.0585), (-0.0399, 0.0105, 0.1122)),
        pad_y=(-0.0089, 0.0089),
        pad_z=(0.0945, 0.1122),
        finger_travel=0.0399,
        max_grasp_force=70.0,
        hand_mass=0.73,
        finger_mass=0.015,
        notes="Boxes bounding the ACRONYM collision mesh parts; Panda continuous grasp force 70 N.",
    )


class LinkageSimulationUnsupported(SpecError):
    """The simulation cannot model this gripper's linkage fingers: its description carries no linkage MJCF."""
