"""Exact collision certificates for scattered sampler poses, in front of the feasibility filter.

Sampler poses are all different, so the per-orientation bulk certificates of
:mod:`graspgrid.fastfilter` do not apply and every near-surface box goes to FCL.
:class:`CertifiedFilter` proves many *collisions* first, vectorised: each solid part
(palm, fingers) is covered by a few balls inscribed in the box shrunk by ``DELTA``; if a
surface sample (a vertex of a midpoint subdivision of the mesh: a point of the surface)
lies in such a ball, it lies in the part at depth >= DELTA, so the triangle through it
meets the box and FCL — hence the reference filter — reports contact: the outcome is
``collision`` (collision takes precedence over everything). One KD-tree query per ball
and pose (k = 1 with a distance bound). All other poses go to the wrapped filter, so
outcomes equal the reference filter's exactly; the certificates only save FCL calls.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from ..filters import Outcome
from ..transforms import quat_to_matrix

DELTA = 2e-5  # m, same margin as graspgrid.fastfilter keeps from grazing contacts
SAMPLE_EDGE = 0.003  # m, subdivision edge of the surface samples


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

    def __init__(self, inner, obj, gripper):
        self.inner = inner
        v, _ = trimesh.remesh.subdivide_to_size(obj.mesh.vertices, obj.mesh.faces, max_edge=SAMPLE_EDGE)
        self._tree = cKDTree(np.asarray(v, np.float64))
        self._balls = [inscribed_balls(part.lo, part.hi) for part in gripper.collision_parts]
        self.certified = 0

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        p = np.asarray(positions, np.float64).reshape(-1, 3)
        q = np.asarray(quats, np.float64).reshape(-1, 4)
        out = np.empty(len(p), np.uint8)
        if len(p) == 0:
            return out
        R = quat_to_matrix(q)
        hit = np.zeros(len(p), bool)
        for centres, r in self._balls:
            for c in centres:
                todo = np.flatnonzero(~hit)
                if len(todo) == 0:
                    break
                w = p[todo] + R[todo] @ c
                d, _ = self._tree.query(w, k=1, distance_upper_bound=r)
                hit[todo[np.isfinite(d)]] = True
        out[hit] = Outcome.COLLISION
        rest = np.flatnonzero(~hit)
        if len(rest):
            out[rest] = self.inner.classify(p[rest], q[rest])
        self.certified += int(hit.sum())
        return out
