"""Area-uniform surface points of a mesh from uniforms (pseudo or quasi-random)."""

from __future__ import annotations

import numpy as np
import trimesh


class SurfacePoints:
    """Map (n,3) uniforms to (points (n,3) [m], outward unit normals (n,3), face indices (n,)).

    u[:,0] picks a triangle by the inverse CDF of the face areas, u[:,1:] the point in it
    (the square-root barycentric map), so uniform u gives area-uniform points and a
    low-discrepancy u gives a low-discrepancy point set.
    """

    def __init__(self, mesh: trimesh.Trimesh):
        self.mesh = mesh
        self.tri = np.asarray(mesh.triangles, np.float64)
        self.normals = np.asarray(mesh.face_normals, np.float64)
        area = np.asarray(mesh.area_faces, np.float64)
        self.cdf = np.cumsum(area) / area.sum()

    def points(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = np.minimum(np.searchsorted(self.cdf, u[:, 0], side="right"), len(self.cdf) - 1)
        r1 = np.sqrt(u[:, 1])[:, None]
        r2 = u[:, 2][:, None]
        a, b, c = self.tri[f, 0], self.tri[f, 1], self.tri[f, 2]
        p = (1 - r1) * a + r1 * (1 - r2) * b + r1 * r2 * c
        return p, self.normals[f], f
