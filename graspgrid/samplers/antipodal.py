"""``antipodal``(α, s_min): two contacts along a ray through the object, the pads centred between them.

Per sample: a surface point p1 (area-uniform) with outward normal n; a ray from p1 in a
direction r within angle α of the inward normal −n (uniform in solid angle); the
*farthest* intersection of the ray with the surface as the second contact p2 (so the
pads straddle every wall the ray crosses); the closing axis (hand x) along r; the pads'
centre (TCP, hand-frame (0, 0, tcp_z)) at m = (p1 + p2)/2 + s·a, with a the approach
axis (hand +z) perpendicular to r at a uniform roll in [0, 2π) about the ray, and the
standoff s uniform in [s_min, 0] (s < 0 backs the hand off along −a, moving the
contacts towards the fingertips). Rays that leave the mesh without a second hit (only
possible through numerical grazing) are dropped and counted as attempts.

Ray casting: trimesh's ray intersector (Embree through embreex when installed),
vectorised over a batch; the farthest hit is found as the first hit of the reversed ray
cast from beyond the object.

Parameters: ``alpha`` ∈ [0, π/2] [rad]; ``s_min`` ∈ [−finger length, 0] [m];
``qmc`` = none | sobol | halton (7 uniform dimensions: surface 3, ray 2, roll 1, standoff 1).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.geometry.transforms import matrix_to_quat
from graspgrid.samplers.base import UniformStream, check_angle, cone_directions, frame_from_xz, orthonormal_perp
from graspgrid.samplers.surface import SurfacePoints

if TYPE_CHECKING:
    from graspgrid.grippers.description import GripperDescription
    from graspgrid.objects.mesh import GraspObject

MIN_WIDTH = 1e-6  # m, a second hit closer than this is the ray's own start


class AntipodalSampler:
    name = "antipodal"
    PARAMS = ("alpha", "s_min", "qmc")

    def __init__(
        self,
        obj: GraspObject,
        gripper: GripperDescription,
        rng: np.random.Generator,
        alpha: float = np.pi / 6,
        s_min: float = 0.0,
        qmc: str = "none",
    ):
        self.alpha = check_angle("alpha", alpha, np.pi / 2)
        z_base = float(min(gripper.left_finger.lo[2], gripper.right_finger.lo[2]))
        finger_length = float(gripper.fingertip_z - z_base)
        if not isinstance(s_min, (int, float)) or not -finger_length - 1e-12 <= float(s_min) <= 0.0:
            raise SpecError(f"s_min must be a length in [-{finger_length:.4f}, 0] m, got {s_min!r}")
        self.s_min = float(s_min)
        self.params = {"alpha": self.alpha, "s_min": self.s_min, "qmc": qmc}
        self.obj, self.gripper = obj, gripper
        self.tcp_z = float(gripper.tcp_z)
        self.surface = SurfacePoints(obj.mesh)
        self.stream = UniformStream(7, rng, qmc)

    def farthest_hits(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """(m,) distance [m] along each ray to its farthest surface hit (NaN if none beyond MIN_WIDTH).

        The farthest hit of the ray from o along d is the *first* hit of the reversed ray
        started beyond the object, at o + L·d (L > the object's diameter), towards −d: one
        first-hit query per ray instead of enumerating every hit.
        """
        L = 2.0 * float(np.linalg.norm(self.obj.mesh.extents)) + 0.01
        far = np.full(len(origins), np.nan)
        if len(origins) == 0:
            return far
        loc, ray, _ = self.obj.mesh.ray.intersects_location(origins + L * dirs, -dirs, multiple_hits=False)
        if len(ray):
            dist = np.einsum("ij,ij->i", loc - origins[ray], dirs[ray])
            ok = dist > MIN_WIDTH
            far[ray[ok]] = dist[ok]
        return far

    def sample_frames(self, m: int) -> dict[str, np.ndarray]:
        """Sampled quantities of the candidates with a second contact: p1, n, r, p2, s, a, R, t."""
        u = self.stream.draw(m)
        p1, n, _ = self.surface.points(u[:, 0:3])
        r = cone_directions(-n, self.alpha, u[:, 3:5]) if self.alpha > 0 else -n
        w = self.farthest_hits(p1, r)
        ok = np.isfinite(w)
        p1, n, r, w, u = p1[ok], n[ok], r[ok], w[ok], u[ok]
        p2 = p1 + w[:, None] * r
        e1, e2 = orthonormal_perp(r)
        roll = 2 * np.pi * u[:, 5]
        a = np.cos(roll)[:, None] * e1 + np.sin(roll)[:, None] * e2
        s = self.s_min * u[:, 6]
        R = frame_from_xz(r, a)
        tcp = 0.5 * (p1 + p2) + s[:, None] * a
        t = tcp - self.tcp_z * a
        return {"p1": p1, "n": n, "r": r, "p2": p2, "s": s, "a": a, "roll": roll, "R": R, "t": t}

    def candidates(self, m: int) -> tuple[np.ndarray, np.ndarray, int]:
        f = self.sample_frames(m)
        return f["t"], matrix_to_quat(f["R"]), m
