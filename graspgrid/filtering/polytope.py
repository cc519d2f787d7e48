"""Exact triangle certificates for a convex gripper part near the surface (the fast filter's band).

The fast filter's per-orientation certificates (:mod:`graspgrid.filtering.fast`) leave a band of
poses where a part comes within a few millimetres of the surface. For a convex part ``P =
{x : A x <= b}`` (unit outward normals) :class:`ConvexBandCertifier` decides most of them from
the mesh triangles themselves, in numpy, for many poses at once:

* **hit**: some triangle has a point at depth >= ``DELTA`` inside P (a vertex in ``P_-δ =
  {A x <= b - δ}``, or a triangle edge crossing ``P_-δ``: clipping the edge's parameter interval
  against every plane). FCL, which the reference asks, reports that contact.
* **clear**: every triangle is farther than ``DELTA`` from P: its patch (a cube of triangles)
  is, by a lower bound of ``s(x) = max_i (A_i x - b_i)`` (``s <= dist(x, P)`` outside P, and
  1-Lipschitz), or its own bounding ball is, or all three of its vertices lie more than ``DELTA``
  beyond one face plane of P, or all of P's vertices lie more than ``DELTA`` to one side of the
  triangle's plane. FCL then reports no contact, and no mesh vertex lies in P.
* otherwise (a triangle within ``DELTA`` of P, or one whose separation needs an edge-edge axis):
  undecided; the caller asks FCL.

Both certificates keep ``DELTA`` (20 µm) from grazing contact, far beyond FCL's own tolerance
(~1e-6 m), as every certificate of the fast filter does. The lower bound of ``s`` is read from a
hand-frame grid (spacing ``FIELD_STEP``) of the exact values at nodes of ``s`` over up to
``FIELD_PLANES`` of the planes (a larger polytope, so a smaller ``s``), minus the distance to the
node: ``s(x) >= s(n) - |x - n|``. The per-pose loops are compiled with numba (``cache=True``: the
first process compiles them once, a few seconds; later ones load them).

Units: metres; ``R`` (3,3) is the hand orientation and ``P`` (n,3) the hand positions in the
object frame, so a point x (object frame) is at ``(x - p) @ R`` in the hand frame.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import trimesh
from numba import njit

from graspgrid.grippers.description import Part

DELTA = 2e-5  # m, margin from grazing contact (the fast filter's)
PATCH_EDGE = 0.005  # m, object-frame cubes that group triangles by centroid
SUPER_EDGE = 0.02  # m, cubes of patches (a multiple of PATCH_EDGE)
FIELD_STEP = 0.002  # m, node spacing of the hand-frame grid of s(x)
FIELD_MARGIN = 0.025  # m, the grid spans the part's bounding box grown by this
FIELD_PLANES = 64  # the grid's s is that of at most this many of the part's face planes


class _PartField:
    """s(x) = max_i (A_i x - b_i) of one convex part at the nodes of a hand-frame grid.

    The grid spans the part's bounding box grown by ``FIELD_MARGIN`` on every side; a point
    beyond it is at least that far from the part.
    """

    def __init__(self, part: Part, step: float = FIELD_STEP):
        A, b = part.halfspaces()
        self.A, self.b = np.ascontiguousarray(A), np.ascontiguousarray(b)
        self.vertices = np.ascontiguousarray(part.mesh_arrays()[0])  # (V,3) hand frame
        self.step = step
        self.origin = np.asarray(part.lo, np.float64) - FIELD_MARGIN
        self.shape = np.floor((np.asarray(part.hi) + FIELD_MARGIN - self.origin) / step).astype(np.int64) + 2
        axes = [self.origin[k] + step * np.arange(self.shape[k]) for k in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        # a subset of the planes bounds a larger polytope: its s is smaller, still a lower bound
        As, bs = A[_spread(A, FIELD_PLANES)], b[_spread(A, FIELD_PLANES)]
        vals = np.empty(len(nodes))
        rows = max(1, 2_000_000 // len(As))
        for s in range(0, len(nodes), rows):
            vals[s : s + rows] = (nodes[s : s + rows] @ As.T - bs).max(axis=1)
        self.values = vals


def _spread(normals: np.ndarray, k: int) -> np.ndarray:
    """Indices of at most k rows of unit normals (F,3), spread over the sphere (greedy farthest point)."""
    if len(normals) <= k:
        return np.arange(len(normals))
    chosen = [int(np.argmax(normals[:, 2]))]
    gap = 1.0 - normals @ normals[chosen[0]]
    for _ in range(k - 1):
        i = int(np.argmax(gap))
        chosen.append(i)
        gap = np.minimum(gap, 1.0 - normals @ normals[i])
    return np.sort(np.asarray(chosen))


@lru_cache(maxsize=64)
def part_field(part: Part) -> _PartField:
    """The (cached) hand-frame grid of s for a convex part."""
    return _PartField(part)


def _groups(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, count) of the runs of equal rows in sorted keys (m,3)."""
    change = np.flatnonzero(np.any(keys[1:] != keys[:-1], axis=1)) + 1
    start = np.concatenate(([0], change))
    return start, np.diff(np.concatenate((start, [len(keys)])))


def _balls(tri: np.ndarray, start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (g,3) and radii (g,) of balls holding each run of triangles tri (T,3,3)."""
    idx = np.repeat(np.arange(len(start)), count)
    lo = np.minimum.reduceat(tri.min(axis=1), start)
    hi = np.maximum.reduceat(tri.max(axis=1), start)
    centre = (lo + hi) / 2
    far = np.sqrt(((tri - centre[idx][:, None, :]) ** 2).sum(-1)).max(axis=1)  # (T,)
    return centre, np.maximum.reduceat(far, start) * (1 + 1e-12) + 1e-12


class ConvexBandCertifier:
    """Per-triangle hit / clear certificates of convex parts against one object mesh (module docstring).

    Triangles are grouped by centroid into cubes of ``PATCH_EDGE`` (patches) and those into cubes of
    ``SUPER_EDGE`` (super-patches); a ball holds each group, so a group whose ball keeps ``DELTA``
    off the part is cleared at once.
    """

    def __init__(self, mesh: trimesh.Trimesh):
        V = np.asarray(mesh.vertices, np.float64)
        F = np.asarray(mesh.faces, np.int64)
        cen = V[F].mean(axis=1)
        key = np.floor((cen - cen.min(axis=0)) / PATCH_EDGE).astype(np.int64)
        sup = key // int(round(SUPER_EDGE / PATCH_EDGE))
        order = np.lexsort((key[:, 2], key[:, 1], key[:, 0], sup[:, 2], sup[:, 1], sup[:, 0]))
        self.faces = np.ascontiguousarray(F[order])
        self.vertices = V
        tri = V[self.faces]
        self.centroids = np.ascontiguousarray(cen[order])
        self.tri_radius = np.sqrt(((tri - self.centroids[:, None]) ** 2).sum(-1)).max(axis=1) * (1 + 1e-12) + 1e-12
        self.patch_start, self.patch_count = _groups(np.hstack([sup[order], key[order]]))
        self.patch_centre, self.patch_radius = _balls(tri, self.patch_start, self.patch_count)
        sup_of_patch = sup[order][self.patch_start]
        self.super_start, self.super_count = _groups(sup_of_patch)  # runs of patches
        tri_start = self.patch_start[self.super_start]
        tri_count = np.add.reduceat(self.patch_count, self.super_start)
        self.super_centre, self.super_radius = _balls(tri, tri_start, tri_count)

    def prepare(self, part: Part) -> None:
        """Build (and cache) the part's grid, and compile (or load) the kernel, now rather than at its first band."""
        part_field(part)
        self.certify(part, np.eye(3), np.zeros((1, 3)))

    def certify(self, part: Part, R: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(hit, clear), each (n,) bool, for the part at poses P (n,3) [m] of one rotation R (3,3)."""
        if len(P) == 0:
            return np.zeros(0, bool), np.zeros(0, bool)
        field = part_field(part)
        status = _certify_poses(
            np.ascontiguousarray(P @ R),  # (n,3): x_hand = x @ R - p @ R
            np.ascontiguousarray(self.super_centre @ R),
            self.super_radius,
            self.super_start,
            self.super_count,
            np.ascontiguousarray(self.patch_centre @ R),
            self.patch_radius,
            self.patch_start,
            self.patch_count,
            np.ascontiguousarray(self.centroids @ R),
            self.tri_radius,
            np.ascontiguousarray(self.vertices @ R),
            self.faces,
            field.A,
            field.b,
            field.values,
            field.origin,
            field.step,
            field.shape,
            field.vertices,
        )
        return status == 1, status == 0


@njit(cache=True, nogil=True)
def _field_lower_bound(  # pragma: no cover - compiled
    x: np.ndarray, values: np.ndarray, origin: np.ndarray, step: float, shape: np.ndarray, margin: float
) -> float:
    """Lower bound of s at hand-frame point x (3,): s(n) - |x - n| at the nearest node n; beyond the grid, margin."""
    idx = 0
    d2 = 0.0
    for k in range(3):
        f = (x[k] - origin[k]) / step
        i = np.floor(f + 0.5)
        if i < 0 or i >= shape[k]:
            return margin
        idx = idx * shape[k] + int(i)
        e = (f - i) * step
        d2 += e * e
    return values[idx] - np.sqrt(d2) - 1e-12


@njit(cache=True, nogil=True)
def _active(  # pragma: no cover - compiled
    A: np.ndarray, b: np.ndarray, x: np.ndarray, bound: float, cand: np.ndarray, ncand: int, out: np.ndarray
) -> int:
    """Write to out the planes of cand[:ncand] whose value at x exceeds -bound; return their count."""
    na = 0
    for a in range(ncand):
        i = cand[a]
        if A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2] - b[i] > -bound:
            out[na] = i
            na += 1
    return na


@njit(cache=True, nogil=True)
def _triangle(  # pragma: no cover - compiled
    t: int,
    sh: np.ndarray,
    tw: np.ndarray,
    tr: np.ndarray,
    vw: np.ndarray,
    faces: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    act: np.ndarray,
    na: int,
    M: np.ndarray,
    pv: np.ndarray,
) -> int:
    """1: the triangle has a point DELTA deep in the part; 0: it keeps DELTA off it; -1: undecided."""
    y0, y1, y2 = tw[t, 0] - sh[0], tw[t, 1] - sh[1], tw[t, 2] - sh[2]
    sc = -np.inf
    for a in range(na):
        i = act[a]
        v = A[i, 0] * y0 + A[i, 1] * y1 + A[i, 2] * y2 - b[i]
        if v > sc:
            sc = v
    if sc > tr[t] + DELTA:
        return 0  # the triangle's ball keeps DELTA off the part
    for a in range(na):
        i = act[a]
        lo = np.inf
        for v in range(3):
            q = faces[t, v]
            m = A[i, 0] * (vw[q, 0] - sh[0]) + A[i, 1] * (vw[q, 1] - sh[1]) + A[i, 2] * (vw[q, 2] - sh[2]) - b[i]
            M[v, a] = m
            if m < lo:
                lo = m
        if lo > DELTA:
            return 0  # all three vertices beyond one face plane
    for v in range(3):  # a vertex DELTA deep
        hi = -np.inf
        for a in range(na):
            if M[v, a] > hi:
                hi = M[v, a]
        if hi <= -DELTA:
            return 1
    for e in range(3):  # an edge crossing P_-δ: its parameter interval clipped by every plane
        v0, v1 = e, (e + 1) % 3
        tlo, thi, ok = 0.0, 1.0, True
        for a in range(na):
            a0 = M[v0, a] + DELTA
            a1 = M[v1, a] + DELTA
            if a0 > 0 and a1 > 0:
                ok = False
                break
            if a0 > 0:
                tlo = max(tlo, a0 / (a0 - a1))
            elif a1 > 0:
                thi = min(thi, a0 / (a0 - a1))
        if ok and tlo < thi:
            return 1
    # the triangle's own plane: every vertex of the part more than DELTA to one side of it
    q0, q1, q2 = faces[t, 0], faces[t, 1], faces[t, 2]
    e1 = vw[q1] - vw[q0]
    e2 = vw[q2] - vw[q0]
    nx, ny, nz = e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]
    ln = np.sqrt(nx * nx + ny * ny + nz * nz)
    if ln > 0:
        nx, ny, nz = nx / ln, ny / ln, nz / ln
        d0 = nx * (vw[q0, 0] - sh[0]) + ny * (vw[q0, 1] - sh[1]) + nz * (vw[q0, 2] - sh[2])
        lo, hi = np.inf, -np.inf
        for v in range(pv.shape[0]):
            d = nx * pv[v, 0] + ny * pv[v, 1] + nz * pv[v, 2] - d0
            lo = min(lo, d)
            hi = max(hi, d)
            if lo <= DELTA and hi >= -DELTA:
                return -1
        return 0
    return -1


@njit(cache=True, nogil=True)
def _certify_poses(  # pragma: no cover - compiled
    shift: np.ndarray,
    sc: np.ndarray,
    sr: np.ndarray,
    sstart: np.ndarray,
    scount: np.ndarray,
    pc: np.ndarray,
    pr: np.ndarray,
    pstart: np.ndarray,
    pcount: np.ndarray,
    tw: np.ndarray,
    tr: np.ndarray,
    vw: np.ndarray,
    faces: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    values: np.ndarray,
    origin: np.ndarray,
    step: float,
    shape: np.ndarray,
    pv: np.ndarray,
) -> np.ndarray:
    """Per pose: 1 hit, 0 clear, -1 undecided (module docstring).

    A plane whose value at a group's centre is <= -(radius + DELTA) holds every point of the group
    DELTA inside it: it can neither separate a triangle of the group nor keep one out of P_-δ, so
    only the other ("active") planes are tested; a group with none lies DELTA deep in the part."""
    n, F = shift.shape[0], A.shape[0]
    status = np.zeros(n, np.int8)
    every = np.arange(F)
    act_s = np.empty(F, np.int64)
    act_p = np.empty(F, np.int64)
    x = np.empty(3)
    M = np.empty((3, F))
    for j in range(n):
        sh = shift[j]
        res = 0
        for g in range(sc.shape[0]):
            for c in range(3):
                x[c] = sc[g, c] - sh[c]
            if _field_lower_bound(x, values, origin, step, shape, FIELD_MARGIN) > sr[g] + DELTA:
                continue
            ns = _active(A, b, x, sr[g] + DELTA, every, F, act_s)
            if ns == 0:
                res = 1
                break
            for k in range(sstart[g], sstart[g] + scount[g]):
                for c in range(3):
                    x[c] = pc[k, c] - sh[c]
                if _field_lower_bound(x, values, origin, step, shape, FIELD_MARGIN) > pr[k] + DELTA:
                    continue
                na = _active(A, b, x, pr[k] + DELTA, act_s, ns, act_p)
                if na == 0:
                    res = 1
                    break
                for t in range(pstart[k], pstart[k] + pcount[k]):
                    r = _triangle(t, sh, tw, tr, vw, faces, A, b, act_p, na, M, pv)
                    if r == 1:
                        res = 1
                        break
                    if r == -1:
                        res = -1
                if res == 1:
                    break
            if res == 1:
                break
        status[j] = res
    return status
