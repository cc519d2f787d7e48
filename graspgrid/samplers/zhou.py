"""``zhou`` (Zhou & Hauser 2017): random lines through the centre of mass, evenly spaced points, random rotations.

Each line passes through the object's centre of mass with a direction uniform on the
sphere. Its positions are evenly spaced, ``spacing`` apart (default 5 mm, the grid step),
over the part of the line inside the bounded region of :mod:`.uniform` (object box grown
by the closing region's reach), starting at a uniformly random phase so the points are
not biased to the centre. Each position gets an independent uniformly random rotation.
The sample density is therefore non-uniform: it falls off as 1/r² away from the centre
of mass. Provably empty candidates (outside the per-orientation grid bound) are dropped
before the filters, as in :mod:`.uniform`.

Parameters: ``spacing`` [m] in (0, 0.1]; ``qmc`` = none | sobol | halton (lines: 3
dimensions, direction and phase; rotations: 3 dimensions).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import position_bounds
from graspgrid.samplers.base import UniformStream, quat_from_uniform

if TYPE_CHECKING:
    from graspgrid.grippers.description import GripperDescription
    from graspgrid.objects.mesh import GraspObject


class ZhouSampler:
    name = "zhou"
    PARAMS = ("spacing", "qmc")

    def __init__(self, obj: GraspObject, gripper: GripperDescription, rng: np.random.Generator, spacing: float = 0.005, qmc: str = "none"):
        if not isinstance(spacing, (int, float)) or not 0 < float(spacing) <= 0.1:
            raise SpecError(f"spacing must be a length in (0, 0.1] m, got {spacing!r}")
        self.obj, self.gripper = obj, gripper
        self.spacing = float(spacing)
        self.params = {"spacing": self.spacing, "qmc": qmc}
        reach = float(np.linalg.norm(gripper.closing_region.corners(), axis=1).max())
        lo, hi = obj.bounds
        self.lo, self.hi = lo - reach, hi + reach
        self.com = np.asarray(obj.mass_properties.center_of_mass, np.float64)
        self.lines = UniformStream(3, rng, qmc)
        self.rots = UniformStream(3, rng, qmc)

    def line_points(self, u: np.ndarray) -> np.ndarray:
        """(total,3) positions [m] of the lines given by uniforms u (L,3): direction (2), phase (1)."""
        z = 1 - 2 * u[:, 0]
        phi = 2 * np.pi * u[:, 1]
        s = np.sqrt(np.maximum(0.0, 1 - z * z))
        d = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)
        # the chord [t0, t1] of the line com + t d inside the box [lo, hi] (com is inside)
        with np.errstate(divide="ignore"):
            a = (self.lo - self.com) / d
            b = (self.hi - self.com) / d
        t0 = np.max(np.minimum(a, b), axis=1)
        t1 = np.min(np.maximum(a, b), axis=1)
        k0 = np.ceil(t0 / self.spacing - u[:, 2]).astype(np.int64)
        k1 = np.floor(t1 / self.spacing - u[:, 2]).astype(np.int64)
        n = np.maximum(k1 - k0 + 1, 0)
        line = np.repeat(np.arange(len(u)), n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + np.repeat(k0, n)
        t = (k + u[line, 2]) * self.spacing
        return self.com + t[:, None] * d[line]

    def candidates(self, m: int) -> tuple[np.ndarray, np.ndarray, int]:
        """About m candidate poses (whole lines), those not provably empty, and how many were drawn."""
        per_line = max(1.0, float(np.linalg.norm(self.hi - self.lo)) / self.spacing * 0.6)
        p = self.line_points(self.lines.draw(max(1, int(round(m / per_line)))))
        q = quat_from_uniform(self.rots.draw(len(p)))
        blo, bhi = position_bounds(self.obj.bounds, q, self.gripper)
        keep = np.all((p >= blo) & (p <= bhi), axis=1)
        return p[keep], q[keep], len(p)
