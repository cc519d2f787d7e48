"""An independent feasibility check for testing the FCL filter: dense surface points, no FCL.

For each gripper part (a box or a convex polytope, and the closing region) at a pose, it
answers True / False / None (undecided) to "does the part meet the object's solid?", from
the part's halfspaces {x : A x <= b} alone (no FCL, no GJK):

* True  — a point sampled *on the object surface* lies strictly inside the part;
* False — no surface point lies within the part's halfspaces relaxed by the sampling
  spacing s (a superset of the part grown by s, so the part cannot meet the surface:
  every surface point is within s of a sample), the part's centre is outside the solid
  (pure-numpy ray-parity test, not the embree one the filter uses), and the object is
  not inside the part;
* None  — anything in between (the surface passes within s of the box boundary).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.description import GripperDescription, Part


class IndependentCheck:
    def __init__(self, mesh: trimesh.Trimesh, gripper: GripperDescription, spacing: float = 0.0015):
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=spacing)
        e = v[f[:, [1, 2, 0]]] - v[f]
        self.s = float(np.sqrt((e**2).sum(-1)).max())
        self.points = v
        self.tree = cKDTree(v)
        self.mesh = mesh
        self.ray = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
        self.gripper = gripper

    def _box(self, box: Part, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        n = len(p)
        out = np.full(n, None, dtype=object)
        center = p + np.einsum("nij,j->ni", R, np.asarray(box.center))
        r = box.bounding_radius + self.s
        A, b = box.halfspaces()  # the part (a box or a convex polytope) is {x : A x <= b}, |A_i| = 1
        needs_contain = []
        for i in range(n):
            idx = self.tree.query_ball_point(center[i], r)  # one pose at a time: memory stays bounded
            if idx:
                local = (self.points[idx] - p[i]) @ R[i]  # object points in the hand frame
                depth = (local @ A.T - b).max(axis=1)  # < 0 inside the part, > s farther than s from it
                if np.any(depth < -1e-9):
                    out[i] = True
                    continue
                if np.any(depth <= self.s):
                    continue  # undecided: surface within s of the part
            needs_contain.append(i)
        if needs_contain:
            ids = np.asarray(needs_contain)
            inside = self.ray.contains_points(center[ids])
            # object wholly inside the box: then its surface samples would be inside too (handled above)
            out[ids] = np.where(inside, True, False)
        return out

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """(N,) object array of 'feasible' / 'empty' / 'collision' / None (undecided)."""
        R = quat_to_matrix(quats)
        parts = [self._box(b, positions, R) for b in self.gripper.collision_parts]
        region = self._box(self.gripper.closing_region, positions, R)
        out = np.full(len(positions), None, dtype=object)
        for i in range(len(positions)):
            ps = [pp[i] for pp in parts]
            if any(x is True for x in ps):
                out[i] = "collision"
            elif all(x is False for x in ps) and region[i] is not None:
                out[i] = "feasible" if region[i] else "empty"
        return out
