"""``approach`` surface(α, β): approach a random surface point from near its normal.

Per sample: a surface point p (area-uniform) with outward normal n; a direction d within
angle α of n (uniform in solid angle); a standoff s uniform in [0, finger length] along d;
an approach vector a within angle β of −d (the hand's +z, pointing at the surface);
a roll uniform in [0, 2π) about a.

Standoff reference (a decision; the paper's text does not fix it): the point
F = p + s·d is the *finger base* on the hand axis, hand-frame (0, 0, z_base) with
z_base the lowest z of the finger boxes (0.0585 m for the Panda), and finger length =
fingertip_z − z_base (0.0537 m). So s = 0 puts the finger base (palm side) on the
surface point and s = finger length puts the fingertips level with it: over the range
the surface point slides along the whole length of the fingers, through the pads
(TCP at s = tcp_z − z_base = 0.0449 m). Hand origin = F − z_base·a.

approach(0, 0): d = n and a = −n exactly: the approach axis is exactly the inward normal.

Parameters: ``alpha`` ∈ [0, π], ``beta`` ∈ [0, π] [rad]; ``qmc`` = none | sobol | halton
(9 uniform dimensions: surface 3, direction 2, standoff 1, approach 2, roll 1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from graspgrid.geometry.transforms import matrix_to_quat
from graspgrid.samplers.base import UniformStream, check_angle, cone_directions, frame_from_z
from graspgrid.samplers.surface import SurfacePoints

if TYPE_CHECKING:
    from graspgrid.grippers.description import GripperDescription
    from graspgrid.objects.mesh import GraspObject


class ApproachSampler:
    name = "approach"
    PARAMS = ("alpha", "beta", "qmc")

    def __init__(
        self,
        obj: GraspObject,
        gripper: GripperDescription,
        rng: np.random.Generator,
        alpha: float = 0.0,
        beta: float = 0.0,
        qmc: str = "none",
    ):
        self.alpha = check_angle("alpha", alpha, np.pi)
        self.beta = check_angle("beta", beta, np.pi)
        self.params = {"alpha": self.alpha, "beta": self.beta, "qmc": qmc}
        self.obj, self.gripper = obj, gripper
        self.z_base = float(min(gripper.left_finger.lo[2], gripper.right_finger.lo[2]))
        self.finger_length = float(gripper.fingertip_z - self.z_base)
        self.surface = SurfacePoints(obj.mesh)
        self.stream = UniformStream(9, rng, qmc)

    def sample_frames(self, m: int) -> dict[str, np.ndarray]:
        """The sampled quantities of m candidates: p, n, d, s, a, roll, R (m,3,3), t (m,3)."""
        u = self.stream.draw(m)
        p, n, _ = self.surface.points(u[:, 0:3])
        d = cone_directions(n, self.alpha, u[:, 3:5]) if self.alpha > 0 else n.copy()
        s = u[:, 5] * self.finger_length
        a = cone_directions(-d, self.beta, u[:, 6:8]) if self.beta > 0 else -d
        roll = 2 * np.pi * u[:, 8]
        R = frame_from_z(a, roll)
        t = p + s[:, None] * d - self.z_base * a
        return {"p": p, "n": n, "d": d, "s": s, "a": a, "roll": roll, "R": R, "t": t}

    def candidates(self, m: int) -> tuple[np.ndarray, np.ndarray, int]:
        f = self.sample_frames(m)
        return f["t"], matrix_to_quat(f["R"]), m
