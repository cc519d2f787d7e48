"""``uniform``: uniform positions over the bounded region × uniformly random rotations.

The bounded region is the orientation-free bound of :mod:`graspgrid.geometry.grid`: the object's
axis-aligned box grown on every side by the closing region's reach from the hand origin
(the largest |c| over its corners, 0.1195 m for the Panda), so every pose whose closing
region can meet the object lies in it. A candidate whose position is outside the exact
per-orientation bound of its rotation (a Minkowski difference of boxes) is provably
``empty`` and is rejected before the filters (counted as an attempt): the accepted
distribution is unchanged, it only saves filter calls.

Parameters: ``qmc`` = none | sobol | halton (6 uniform dimensions: 3 position, 3 rotation).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from graspgrid.geometry.grid import position_bounds
from graspgrid.samplers.base import UniformStream, quat_from_uniform

if TYPE_CHECKING:
    from graspgrid.grippers.description import GripperDescription
    from graspgrid.objects.mesh import GraspObject


class UniformSampler:
    name = "uniform"
    PARAMS = ("qmc",)

    def __init__(self, obj: GraspObject, gripper: GripperDescription, rng: np.random.Generator, qmc: str = "none"):
        self.obj, self.gripper = obj, gripper
        self.params = {"qmc": qmc}
        reach = float(np.linalg.norm(gripper.closing_region.corners(), axis=1).max())
        lo, hi = obj.bounds
        self.lo, self.hi = lo - reach, hi + reach
        self.stream = UniformStream(6, rng, qmc)

    def candidates(self, m: int) -> tuple[np.ndarray, np.ndarray, int]:
        """(positions (k,3) [m], quats (k,4), m drawn): the drawn poses not provably empty."""
        u = self.stream.draw(m)
        p = self.lo + u[:, :3] * (self.hi - self.lo)
        q = quat_from_uniform(u[:, 3:])
        blo, bhi = position_bounds(self.obj.bounds, q, self.gripper)
        keep = np.all((p >= blo) & (p <= bhi), axis=1)
        return p[keep], q[keep], m
