"""The one description of the parallel-jaw gripper.

Both the collision filter (:mod:`graspgrid.filtering.exact`) and the MuJoCo model are built
from :class:`GripperDescription`, so the two cannot disagree about where the
gripper is.

Frame (ACRONYM / graspsampling-py / contact_graspnet convention): origin at the
hand base (the flange), approach along +z, fingers closing along ±x, the left
finger at +x. All numbers are metres, in this hand frame. The franka_description /
MuJoCo-menagerie ``panda_hand`` frame is this one rotated -90° about z (fingers
along ±y there).

Geometry of the Franka Panda hand
---------------------------------
Every part is an axis-aligned box in the hand frame (fingers in their open pose).
Boxes are conservative bounding boxes of the ACRONYM collision mesh parts
(``franka_gripper_collision_mesh.stl``): the finger boxes enclose the slightly
tapered ACRONYM fingers (≤ 2.2 mm of taper at the tip), and the palm box encloses
the rounded hand body. Boxes collide exactly and fast in both FCL and MuJoCo.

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

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the hand frame. ``center`` and ``half_extents`` in metres."""

    name: str
    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]

    @classmethod
    def from_bounds(cls, name: str, lo: tuple[float, float, float], hi: tuple[float, float, float]) -> "Box":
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


@dataclass(frozen=True)
class GripperDescription:
    """A parallel-jaw gripper: a static palm, two fingers on prismatic joints, pads.

    The fingers are described *open* (joint position ``finger_travel``). Finger
    ``i`` moves by ``-sign_i * q`` along x as it closes by ``q`` (left finger at +x).
    """

    name: str
    palm: tuple[Box, ...]
    left_finger: Box
    right_finger: Box
    pad_y: tuple[float, float]  # pad extent across the closing direction [m]
    pad_z: tuple[float, float]  # pad extent along the approach axis [m]
    finger_travel: float  # joint range of each finger [m], 0 = open ... travel = closed
    max_grasp_force: float  # [N], continuous grasp force for the force-limited closing
    hand_mass: float  # [kg], palm (hand) body
    finger_mass: float  # [kg], each finger
    notes: str = field(default="", compare=False)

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
    def collision_parts(self) -> tuple[Box, ...]:
        """Every solid part of the open gripper, in the hand frame."""
        return (*self.palm, self.left_finger, self.right_finger)

    @property
    def closing_region(self) -> Box:
        """The box between the open pads, swept by the pads when the fingers close."""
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

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("notes")
        return d

    def content_hash(self) -> str:
        """Stable 16-hex-digit hash of the geometry and limits (not of ``notes``)."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def franka_panda() -> GripperDescription:
    """The Franka Emika Panda hand in the ACRONYM hand frame (see the module docstring)."""
    return GripperDescription(
        name="franka_panda",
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


GRIPPERS = {"franka_panda": franka_panda}


def get_gripper(name: str) -> GripperDescription:
    try:
        return GRIPPERS[name]()
    except KeyError:
        from .errors import SpecError

        raise SpecError(f"unknown gripper {name!r}; known: {sorted(GRIPPERS)}") from None
