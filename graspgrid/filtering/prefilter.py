"""Exact collision certificates for scattered sampler poses, in front of the feasibility filter.

Sampler poses are all different, so the per-orientation bulk certificates of
:mod:`graspgrid.filtering.fast` do not apply and every near-surface box goes to FCL.
:class:`CertifiedFilter` proves many *collisions* first, vectorised: each solid part
(palm, fingers) is covered by a few balls inscribed in its inner boxes (the box itself, or
boxes inside a convex part: :meth:`~graspgrid.grippers.description.ConvexPart.inner_boxes`) shrunk by ``DELTA``; if a
surface sample (a vertex of a midpoint subdivision of the mesh: a point of the surface)
lies in such a ball, it lies in the part at depth >= DELTA, so the triangle through it
meets the part and FCL — hence the reference filter — reports contact: the outcome is
``collision`` (collision takes precedence over everything). One KD-tree query per ball
and pose (k = 1 with a distance bound). All other poses go to the wrapped filter, so
outcomes equal the reference filter's exactly; the certificates only save FCL calls.

Most of the ball tests are decided without the KD-tree: a distance grid (spacing
``GRID``) holds, at each node n, the distance D(n) to the nearest surface sample. The
distance to the sample set is 1-Lipschitz, so for a ball centre w whose nearest node is
n (|w − n| ≤ s = GRID·√3/2): D(n) + s ≤ r proves a sample inside the ball (a hit),
D(n) − s > r proves none (a miss); only the few in between are queried exactly. The
set of certified poses is therefore exactly the KD-tree-only one.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from graspgrid.filtering.exact import Classifier, Outcome
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.description import GripperDescription
from graspgrid.objects.mesh import GraspObject

DELTA = 2e-5  # m, same margin as graspgrid.filtering.fast keeps from grazing contacts
SAMPLE_EDGE = 0.003  # m, subdivision edge of the surface samples
GRID = 0.002  # m, spacing of the distance grid that decides most ball tests without the KD-tree
MAX_GRID_NODES = 8_000_000  # larger objects get a coarser grid (the test stays exact, only fewer are decided)


def inscribed_balls(lo: np.ndarray, hi: np.ndarray, delta: float = DELTA) -> tuple[np.ndarray, float]:
    """Centres (k,3) and radius of balls inside the box [lo+δ, hi-δ], spaced along its longer axes."""
    lo, hi = np.asarray(lo, float) + delta, np.asarray(hi, float) - delta
    half = (hi - lo) / 2
    r = float(half.min())
    axes = []
    for a in range(3):
        n = max(1, int(np.ceil((hi[a] - lo[a] - 2 * r) / r)) + 1) if half[a] > r + 1e-12 else 1
        axes.append(np.linspace(lo[a] + r, hi[a] - r, n) if n > 1 else np.array([(lo[a] + hi[a]) / 2]))
    c = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return c, r


class CertifiedFilter:
    """``classify`` like the wrapped filter (same outcomes), with vectorised collision certificates first."""

    def __init__(self, inner: Classifier, obj: GraspObject, gripper: GripperDescription) -> None:
        self.inner = inner
        v, _ = trimesh.remesh.subdivide_to_size(obj.mesh.vertices, obj.mesh.faces, max_edge=SAMPLE_EDGE)
        pts = np.asarray(v, np.float64)
        self._tree = cKDTree(pts)
        self._balls = [inscribed_balls(b.lo, b.hi) for part in gripper.collision_parts for b in part.inner_boxes()]
        for part in gripper.collision_parts:  # every ball DELTA deep inside its convex part (the halfspaces say so)
            A, b = part.halfspaces()
            for box in part.inner_boxes():
                c, r = inscribed_balls(box.lo, box.hi)
                if not np.all(c @ A.T + r <= b - DELTA + 1e-12):
                    raise AssertionError(f"an inscribed ball of {part.name!r} leaves the part")
        self._centres = np.concatenate([c for c, _ in self._balls])  # (B,3) in the hand frame
        self._radii = np.concatenate([np.full(len(c), r) for c, r in self._balls])  # (B,)
        self._build_grid(pts, float(self._radii.max()))
        self.certified = 0

    def _build_grid(self, pts: np.ndarray, rmax: float) -> None:
        g = GRID
        lo, hi = pts.min(axis=0) - rmax - 2 * g, pts.max(axis=0) + rmax + 2 * g
        while np.prod(np.ceil((hi - lo) / g) + 1) > MAX_GRID_NODES:
            g *= 1.25
        shape = (np.ceil((hi - lo) / g) + 1).astype(np.int64)
        axes = [lo[a] + g * np.arange(shape[a]) for a in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        # beyond rmax + g the exact value does not matter (a miss either way): inf
        d, _ = self._tree.query(nodes, k=1, distance_upper_bound=rmax + 2 * g)
        self._grid = d.reshape(tuple(shape))
        self._lo, self._g, self._shape = lo, g, shape
        self._slack = g * np.sqrt(3.0) / 2 + 1e-9  # |w - nearest node| bound, plus rounding

    def _hits(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(N,) bool: a surface sample lies in one of the inscribed balls of some part, at each pose."""
        hit = np.zeros(len(p), bool)
        maybe_n, maybe_b = [], []
        sy, sz = self._shape[1] * self._shape[2], self._shape[2]
        flat = self._grid.reshape(-1)
        for b, (c, rad) in enumerate(zip(self._centres, self._radii)):
            todo = np.flatnonzero(~hit)  # a pose with one certified ball needs no more
            if len(todo) == 0:
                break
            w = p[todo] + R[todo] @ c  # ball centres in the object frame (n,3)
            ijk = np.rint((w - self._lo) * (1.0 / self._g)).astype(np.int64)
            inside = np.all((ijk >= 0) & (ijk < self._shape), axis=1)
            d = np.full(len(todo), np.inf)
            ii = ijk[inside]
            d[inside] = flat[ii[:, 0] * sy + ii[:, 1] * sz + ii[:, 2]]
            hit[todo[d + self._slack <= rad]] = True
            amb = (d - self._slack <= rad) & (d + self._slack > rad)
            if amb.any():
                maybe_n.append(todo[amb])
                maybe_b.append(np.full(int(amb.sum()), b))
        if maybe_n:  # undecided by the grid: the exact KD-tree test, for poses not certified meanwhile
            n_idx, b_idx = np.concatenate(maybe_n), np.concatenate(maybe_b)
            keep = ~hit[n_idx]
            n_idx, b_idx = n_idx[keep], b_idx[keep]
            w = p[n_idx] + np.einsum("nij,nj->ni", R[n_idx], self._centres[b_idx])
            for rad in np.unique(self._radii[b_idx]):  # distance bounds are scalars: one query per radius
                sel = self._radii[b_idx] == rad
                dd, _ = self._tree.query(w[sel], k=1, distance_upper_bound=rad)
                hit[n_idx[sel][np.isfinite(dd)]] = True
        return hit

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        p = np.asarray(positions, np.float64).reshape(-1, 3)
        q = np.asarray(quats, np.float64).reshape(-1, 4)
        out = np.empty(len(p), np.uint8)
        if len(p) == 0:
            return out
        R = quat_to_matrix(q)
        hit = np.zeros(len(p), bool)
        for s in range(0, len(p), 4096):  # bounded (N,B,3) temporaries
            hit[s : s + 4096] = self._hits(p[s : s + 4096], R[s : s + 4096])
        out[hit] = Outcome.COLLISION
        rest = np.flatnonzero(~hit)
        if len(rest):
            out[rest] = self.inner.classify(p[rest], q[rest])
        self.certified += int(hit.sum())
        return out
