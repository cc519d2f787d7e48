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

What it computes is that definition; how is kept cheap (~10 ms a pose rather than ~100 ms) by skipping work
that cannot change an answer: surface points outside the relaxed part's bounds, halfspace depths of points a
few halfspaces already put farther than s, parts of poses another part has already made a collision, and the
closing region where some part is not clear (see :meth:`IndependentCheck.classify`).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.description import GripperDescription, Part


def _spread(A: np.ndarray, k: int) -> np.ndarray:
    """Indices of k rows of the unit normals A spread over the sphere (greedy farthest point)."""
    sel = [int(np.argmax(A[:, 0]))]
    d = np.full(len(A), np.inf)
    while len(sel) < min(k, len(A)):
        d = np.minimum(d, ((A - A[sel[-1]]) ** 2).sum(axis=1))
        sel.append(int(np.argmax(d)))
    return np.asarray(sel)


class IndependentCheck:
    def __init__(self, mesh: trimesh.Trimesh, gripper: GripperDescription, spacing: float = 0.0015):
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=spacing)
        e = v[f[:, [1, 2, 0]]] - v[f]
        self.s = float(np.sqrt((e**2).sum(-1)).max())
        self.points = np.ascontiguousarray(v, dtype=float)
        self.tree = cKDTree(self.points)
        self.mesh = mesh
        self.ray = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
        self.gripper = gripper

    def _relaxed_bounds(self, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hand-frame bounds (lo, hi) of the relaxed part {x : A x <= b + s}, grown by 1e-6 m (6 LPs).

        A point outside them violates a relaxed halfspace, so its depth (below) is > s: it can neither
        make the part True nor undecided, and skipping it changes no answer. (A speed-up only: the
        hull parts have ~200 halfspaces and most surface points in their bounding ball lie outside.)
        """
        from scipy.optimize import linprog

        lo, hi = np.empty(3), np.empty(3)
        for k in range(3):
            c = np.zeros(3)
            c[k] = 1.0
            for sign, out in ((1.0, lo), (-1.0, hi)):
                res = linprog(sign * c, A_ub=A, b_ub=b + self.s, bounds=[(None, None)] * 3, method="highs")
                assert res.status == 0, res.message
                out[k] = sign * res.fun
        return lo - 1e-6, hi + 1e-6

    def _box(self, box: Part, p: np.ndarray, R: np.ndarray, todo: np.ndarray | None = None) -> np.ndarray:
        """(N,) True / False / None per pose, for the poses in ``todo`` (all by default; the others stay None)."""
        n = len(p)
        out = np.full(n, None, dtype=object)
        center = p + np.einsum("nij,j->ni", R, np.asarray(box.center))
        r = box.bounding_radius + self.s
        A, b = box.halfspaces()  # the part (a box or a convex polytope) is {x : A x <= b}, |A_i| = 1
        lo, hi = self._relaxed_bounds(A, b)
        few = _spread(A, 16)  # a few of the halfspaces: depth over them <= depth over all
        needs_contain = []
        for i in range(n) if todo is None else np.flatnonzero(todo):
            idx = self.tree.query_ball_point(center[i], r)  # one pose at a time: memory stays bounded
            if idx:
                local = (self.points[idx] - p[i]) @ R[i]  # object points in the hand frame
                local = local[np.all((local >= lo) & (local <= hi), axis=1)]  # the others have depth > s
                # depth = (local @ A.T - b).max(axis=1): < 0 inside the part, > s farther than s from it.
                # Computed only where it can be <= s (the few halfspaces' depth <= s, with 1e-9 m to spare),
                # and first on the 64 points deepest by those: a point inside answers True at once.
                shallow = (local @ A[few].T - b[few]).max(axis=1)
                local, shallow = local[shallow <= self.s + 1e-9], shallow[shallow <= self.s + 1e-9]
                first = np.argsort(shallow, kind="stable")[:64]
                if np.any((local[first] @ A.T - b).max(axis=1) < -1e-9):
                    out[i] = True
                    continue
                depth = (local @ A.T - b).max(axis=1)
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
        positions = np.asarray(positions, dtype=float)  # a plain array (trimesh's TrackedArray is slow to index)
        R = quat_to_matrix(quats)
        # A part that meets the object makes the pose a collision whatever the others say, and the closing
        # region matters only where no part can meet it: so each part is checked only on the poses no part
        # has made a collision yet (the cheap parts, fewest halfspaces, first), the region only where every
        # part is False. The answers are those of checking everything everywhere.
        todo = np.ones(len(positions), dtype=bool)
        parts = []
        for b in sorted(self.gripper.collision_parts, key=lambda part: len(part.halfspaces()[0])):
            parts.append(self._box(b, positions, R, todo))
            todo &= np.array([x is not True for x in parts[-1]], dtype=bool)
        clear = np.array([all(pp[i] is False for pp in parts) for i in range(len(positions))], dtype=bool)
        region = self._box(self.gripper.closing_region, positions, R, clear)
        out = np.full(len(positions), None, dtype=object)
        for i in range(len(positions)):
            ps = [pp[i] for pp in parts]
            if any(x is True for x in ps):
                out[i] = "collision"
            elif all(x is False for x in ps) and region[i] is not None:
                out[i] = "feasible" if region[i] else "empty"
        return out
