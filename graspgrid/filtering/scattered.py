"""Exact feasibility filter for scattered (sampler) poses: per-pose certificates, FCL only where they cannot decide.

Sampler poses all differ in orientation, so the per-orientation bulk certificates of
:mod:`graspgrid.filtering.fast` never apply. :class:`ScatteredFilter` returns, for every pose,
exactly what the reference :class:`graspgrid.filtering.exact.FeasibilityFilter` returns, from
three per-pose certificates; whatever none of them decides gets the reference's own code
(:meth:`FeasibilityFilter._intersects`: the same FCL objects, the same transforms).

The reference's semantics (see :mod:`graspgrid.filtering.fast`): for a part ``B`` (palm, finger,
closing region: a box or a convex polytope ``{x : A x <= b}`` in the hand frame)

    intersects(B) = FCL(B vs the surface triangles) OR contains(centre of B) OR (mesh vertex 0 in B),

the outcome is ``collision`` if some part intersects (an OR, so the order of the tests does not
matter), else ``feasible`` if the region intersects, else ``empty``. FCL resolves grazing contacts
to ~1e-6 m; every certificate below keeps ``DELTA`` (20 µm) from grazing contact.

Certificates, per pose
----------------------
1. **Inscribed balls**: balls ``DELTA`` deep inside each part (:func:`part_balls`: for a convex part
   ``{A x <= b}`` the ball about c of radius ``min_i (b_i - A_i c) - DELTA`` (unit normals), greedy over a
   grid of centres; for a box the inscribed balls of :mod:`graspgrid.filtering.prefilter`), and likewise
   inside the closing region. A surface sample within a ball lies ``DELTA`` deep in the part: FCL reports
   contact (``collision``; for the region, ``intersects``). Decided by the distance grid of
   :class:`~graspgrid.filtering.prefilter.CertifiedFilter` alone (``D(node) + slack <= radius``, the
   distance to the samples being 1-Lipschitz); undecided balls are left to certificate 2.
2. **Triangles** (the per-triangle certificates of :mod:`graspgrid.filtering.polytope`, applied with a
   per-pose rotation): the part's planes and vertices are moved into the object frame (``A R^T``,
   ``b + A R^T p``, ``p + R v``) and tested against the mesh triangles, grouped into patches and
   super-patches with bounding balls:

   * a group whose ball keeps ``DELTA`` off the part's bounding ball, or off the part by the lower
     bound of ``s(x) = max_i (A_i x - b_i)`` read from the part's hand-frame grid
     (:func:`~graspgrid.filtering.polytope.part_field`, at ``R^T (x - p)``), is skipped: all its
     triangles keep ``DELTA`` off the part;
   * **hit**: a triangle point at depth >= ``DELTA`` in the part (a vertex, or a triangle edge
     crossing the part shrunk by ``DELTA``): FCL reports contact, ``intersects``;
   * **clear**: every triangle keeps ``DELTA`` off the part (skipped groups, or per triangle: its ball,
     one face plane of the part with all three vertices ``DELTA`` beyond it, the triangle's plane
     with every part vertex ``DELTA`` to one side, or one of the triangle's in-plane edge normals
     ``n x e`` (oriented away from the third vertex) with every part vertex ``DELTA`` beyond the
     edge: separating axes, so the distance exceeds ``DELTA``). FCL reports no contact, so ``intersects`` is
     ``contains(centre) OR (vertex 0 in B)``, evaluated by the reference's own expressions
     (:meth:`ObjectScene.contains`, :meth:`Part.contains`) on the same points;
   * otherwise undecided: the reference's ``_intersects`` for that part at those poses.

   The closing region (a box, 6 planes) gets the same certificates, then ``feasible`` / ``empty``.

The rotation into the object frame changes values by float64 rounding (~1e-17 m on objects of a
few decimetres), nothing against the 20 µm margins; the grid bound ``s(n) - |x - n|`` holds because
``s`` is 1-Lipschitz (unit normals). The kernels are compiled with numba (``cache=True``).

Parts are tested cheapest first (fewest planes): the outcome is an OR, so only the work changes.
Containment is the reference's own ray test (:meth:`ObjectScene.contains`), one call per batch.
Nothing of the per-orientation machinery (summed-area tables, label grids) is built.

Units: metres; quaternions (w, x, y, z); poses are the hand frame in the object frame.
"""

from __future__ import annotations

import numpy as np
import trimesh
from numba import njit
from scipy.spatial import cKDTree

from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.filtering.polytope import DELTA, FIELD_MARGIN, ConvexBandCertifier, _active, _field_lower_bound, _triangle, part_field
from graspgrid.filtering.prefilter import GRID, SAMPLE_EDGE, CertifiedFilter, inscribed_balls
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.description import Box, GripperDescription, Part
from graspgrid.objects.mesh import GraspObject


class _PartData:
    """A part's arrays as the kernel reads them (hand frame)."""

    def __init__(self, part: Part):
        field = part_field(part)
        self.part = part
        self.A, self.b = field.A, field.b
        self.pv = field.vertices
        self.centre = np.asarray(part.center, np.float64)
        self.radius = float(np.linalg.norm(self.pv - self.centre, axis=1).max()) * (1 + 1e-12) + 1e-12
        self.field = field


BALL_STEP = 0.002  # m, spacing of the candidate ball centres inside a convex part
MIN_BALL = 0.0025  # m, smaller balls never beat the distance grid's slack (GRID * sqrt(3) / 2)
MAX_BALLS = 32  # per part


def part_balls(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """Centres (k,3) (hand frame) and radii (k,) of balls DELTA deep inside a part.

    A box: :func:`~graspgrid.filtering.prefilter.inscribed_balls`. A convex part {A x <= b} (unit normals): the
    largest ball about c inside it shrunk by DELTA has radius min_i (b_i - A_i c) - DELTA; centres from a grid
    (``BALL_STEP``) inside the part, largest first, each kept unless its centre lies within (radius - the grid's slack) of a kept one.
    """
    if isinstance(part, Box):
        c, r = inscribed_balls(part.lo, part.hi)
        return c, np.full(len(c), r)
    A, b = part.halfspaces()
    axes = [np.arange(lo + BALL_STEP / 2, hi, BALL_STEP) for lo, hi in zip(part.lo, part.hi)]
    cand = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    rad = (b[None, :] - cand @ A.T).min(axis=1) - DELTA - 1e-9  # 1 nm against rounding
    keep = rad >= MIN_BALL
    cand, rad = cand[keep], rad[keep]
    slack = GRID * np.sqrt(3.0) / 2
    chosen: list[int] = []
    for i in np.argsort(-rad, kind="stable"):
        if len(chosen) >= MAX_BALLS:
            break
        if chosen:
            d = np.linalg.norm(cand[chosen] - cand[i], axis=1)
            if np.any(d < rad[chosen] - slack):
                continue  # its centre lies in a kept ball's effective (grid-decidable) part
        chosen.append(int(i))
    c, r = cand[chosen], rad[chosen]
    if len(c) and not np.all(c @ A.T + r[:, None] <= b - DELTA + 1e-12):
        raise AssertionError(f"a ball of {part.name!r} leaves the part")
    return c.reshape(-1, 3), r


class ScatteredFilter(CertifiedFilter):
    """``classify`` with the reference's outcomes, for scattered poses (module docstring).

    ``inner`` is the reference filter whose FCL objects and code decide what no certificate does.
    Counters: ``certified`` (poses decided by an inscribed ball), ``stats`` (part tests by certificate).
    """

    inner: FeasibilityFilter

    def __init__(self, obj: GraspObject, gripper: GripperDescription, reference: FeasibilityFilter | None = None):
        ref = reference if reference is not None else FeasibilityFilter(obj, gripper)
        self.inner = ref
        v, _ = trimesh.remesh.subdivide_to_size(obj.mesh.vertices, obj.mesh.faces, max_edge=SAMPLE_EDGE)
        pts = np.asarray(v, np.float64)
        self._tree = cKDTree(pts)
        balls = [part_balls(part) for part in gripper.collision_parts]
        centres, radii = np.concatenate([c for c, _ in balls]), np.concatenate([r for _, r in balls])
        order = np.argsort(-radii, kind="stable")  # the largest balls hit most often: first
        self._centres, self._radii = np.ascontiguousarray(centres[order]), np.ascontiguousarray(radii[order])
        self._build_grid(pts, float(self._radii.max()))
        self.certified = 0
        self._tri = ConvexBandCertifier(obj.mesh)
        # collision is an OR over the parts: the cheapest (fewest planes) first, so that their hits spare the others
        cheap = sorted(range(len(gripper.collision_parts)), key=lambda k: len(gripper.collision_parts[k].halfspaces()[0]))
        self._parts = [_PartData(gripper.collision_parts[k]) for k in cheap]
        self._part_objects = [ref.part_objects[k] for k in cheap]
        self._region = _PartData(gripper.closing_region)
        c, r = inscribed_balls(gripper.closing_region.lo, gripper.closing_region.hi)  # DELTA inside the region (a box)
        self._region_centres, self._region_radii = np.ascontiguousarray(c), np.full(len(c), r)
        self.stats = {"hit": 0, "clear": 0, "reference": 0}
        # compile (or load) the kernel now, not at the first call
        self._status(self._region, np.zeros((1, 3)), np.eye(3)[None])
        _ball_hits(
            np.zeros((1, 3)),
            np.eye(3)[None],
            self._centres,
            self._radii,
            self._grid.reshape(-1),
            self._lo,
            self._g,
            self._shape,
            self._slack,
        )

    def _status(self, d: _PartData, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(n,) int8 per pose: 1 hit, 0 clear, -1 undecided (module docstring, certificate 2)."""
        t, f = self._tri, d.field
        return _certify_scattered(
            np.ascontiguousarray(p),
            np.ascontiguousarray(R),
            t.super_centre,
            t.super_radius,
            t.super_start,
            t.super_count,
            t.patch_centre,
            t.patch_radius,
            t.patch_start,
            t.patch_count,
            t.centroids,
            t.tri_radius,
            t.vertices,
            t.faces,
            d.A,
            d.b,
            d.pv,
            d.centre,
            d.radius,
            f.values,
            f.origin,
            f.step,
            f.shape,
        )

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """Outcome per pose, identical to :meth:`FeasibilityFilter.classify` (positions (N,3) [m], quats (N,4) w,x,y,z).

        Collision is an OR over the parts, so the certificates run part by part on the poses no hit has
        decided yet, then one containment call takes every cleared part (and the region) of the poses
        still undecided, then the reference decides the undecided parts, then the region."""
        p = np.asarray(positions, np.float64).reshape(-1, 3)
        q = np.asarray(quats, np.float64).reshape(-1, 4)
        out = np.full(len(p), Outcome.EMPTY, np.uint8)
        if len(p) == 0:
            return out
        R = quat_to_matrix(q)  # the reference's rotations, bit for bit
        colliding = _ball_hits(p, R, self._centres, self._radii, self._grid.reshape(-1), self._lo, self._g, self._shape, self._slack)
        self.certified += int(colliding.sum())
        ref, st = self.inner, self.stats
        clear, undecided = [], []
        region_hit = region_ball = np.zeros(0, np.int64)
        for d in (*self._parts, self._region):
            if d is self._region:  # inscribed balls of the region first: a sample in one, the region intersects
                idx = np.flatnonzero(~colliding)
                ball = _ball_hits(
                    p[idx],
                    R[idx],
                    self._region_centres,
                    self._region_radii,
                    self._grid.reshape(-1),
                    self._lo,
                    self._g,
                    self._shape,
                    self._slack,
                )
                region_ball = idx[ball]
                idx = idx[~ball]
            else:
                idx = np.flatnonzero(~colliding)
            status = self._status(d, p[idx], R[idx])
            hit = idx[status == 1]
            if d is self._region:
                region_hit = hit
            else:
                colliding[hit] = True
            clear.append(idx[status == 0])
            undecided.append(idx[status == -1])
            st["hit"] += len(hit)
        # contains(centre) OR (vertex 0 in the part), for every cleared part of a pose still undecided
        clear = [c[~colliding[c]] for c in clear]
        inside = self._intersects_clear(p, R, clear)
        for c, ins in zip(clear[:-1], inside[:-1]):
            colliding[c[ins]] = True
        st["clear"] += sum(len(c) for c in clear)
        for d, co, u in zip(self._parts, self._part_objects, undecided[:-1]):
            u = u[~colliding[u]]
            if len(u):
                st["reference"] += len(u)
                colliding[u[ref._intersects(d.part, co, p, R, u)]] = True
        out[colliding] = Outcome.COLLISION
        feasible = np.zeros(len(p), bool)
        feasible[region_hit] = True
        feasible[region_ball] = True
        feasible[clear[-1][inside[-1]]] = True
        u = undecided[-1][~colliding[undecided[-1]]]
        if len(u):
            st["reference"] += len(u)
            feasible[u[ref._intersects(self._region.part, ref.region_object, p, R, u)]] = True
        out[feasible & ~colliding] = Outcome.FEASIBLE
        return out

    def _intersects_clear(self, p: np.ndarray, R: np.ndarray, clear: list[np.ndarray]) -> list[np.ndarray]:
        """Per item (the parts, then the region) and its poses clear[k] (keeping DELTA off the surface): the
        reference's contains(centre) OR (mesh vertex 0 in the part), with one containment call for all."""
        items = (*self._parts, self._region)
        centres = [p[c] + (R[c] @ d.centre) for d, c in zip(items, clear)]
        n = sum(len(c) for c in clear)
        inside = self.inner.scene.contains(np.concatenate(centres)) if n else np.zeros(0, bool)
        out, k = [], 0
        probe = self.inner.scene.probe_vertex
        for d, c in zip(items, clear):
            v_local = np.einsum("nji,nj->ni", R[c], probe - p[c])
            out.append(inside[k : k + len(c)] | d.part.contains(v_local))
            k += len(c)
        return out

    def classify_matrices(self, T: np.ndarray) -> np.ndarray:
        """Like :meth:`classify` for (N,4,4) hand poses in the object frame."""
        from graspgrid.geometry.transforms import matrices_to_poses

        p, q = matrices_to_poses(np.asarray(T))
        return self.classify(p, q)


@njit(cache=True, nogil=True)
def _certify_scattered(  # pragma: no cover - compiled
    P: np.ndarray,
    R: np.ndarray,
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
    pv: np.ndarray,
    centre: np.ndarray,
    radius: float,
    values: np.ndarray,
    origin: np.ndarray,
    step: float,
    shape: np.ndarray,
) -> np.ndarray:
    """Per pose (P (n,3), R (n,3,3)): 1 hit, 0 clear, -1 undecided, in the object frame (module docstring).

    As :func:`graspgrid.filtering.polytope._certify_poses`, with the part moved to the pose instead
    of the mesh: object-frame planes Ao = A R^T, bo = b + Ao p, vertices p + R v."""
    n, F, V = P.shape[0], A.shape[0], pv.shape[0]
    status = np.zeros(n, np.int8)
    every = np.arange(F)
    act_s = np.empty(F, np.int64)
    act_p = np.empty(F, np.int64)
    Ao = np.empty((F, 3))
    bo = np.empty(F)
    pvo = np.empty((V, 3))
    x = np.empty(3)
    xh = np.empty(3)
    cw = np.empty(3)
    zero = np.zeros(3)
    M = np.empty((3, F))
    for j in range(n):
        Rj = R[j]
        pj = P[j]
        moved = False  # the part's planes and vertices in the object frame, once a group comes near
        for r in range(3):
            cw[r] = pj[r] + Rj[r, 0] * centre[0] + Rj[r, 1] * centre[1] + Rj[r, 2] * centre[2]
        res = 0
        for g in range(sc.shape[0]):
            d2 = 0.0
            for c in range(3):
                x[c] = sc[g, c]
                e = x[c] - cw[c]
                d2 += e * e
            lim = sr[g] + radius + DELTA
            if d2 > lim * lim * (1 + 1e-9):
                continue  # the group's ball keeps DELTA off the part's ball
            for c in range(3):
                xh[c] = (x[0] - pj[0]) * Rj[0, c] + (x[1] - pj[1]) * Rj[1, c] + (x[2] - pj[2]) * Rj[2, c]
            if _field_lower_bound(xh, values, origin, step, shape, FIELD_MARGIN) > sr[g] + DELTA:
                continue
            if not moved:
                _move(A, b, pv, Rj, pj, Ao, bo, pvo)
                moved = True
            ns = _active(Ao, bo, x, sr[g] + DELTA, every, F, act_s)
            if ns == 0:
                res = 1
                break
            for k in range(sstart[g], sstart[g] + scount[g]):
                d2 = 0.0
                for c in range(3):
                    x[c] = pc[k, c]
                    e = x[c] - cw[c]
                    d2 += e * e
                lim = pr[k] + radius + DELTA
                if d2 > lim * lim * (1 + 1e-9):
                    continue
                for c in range(3):
                    xh[c] = (x[0] - pj[0]) * Rj[0, c] + (x[1] - pj[1]) * Rj[1, c] + (x[2] - pj[2]) * Rj[2, c]
                if _field_lower_bound(xh, values, origin, step, shape, FIELD_MARGIN) > pr[k] + DELTA:
                    continue
                na = _active(Ao, bo, x, pr[k] + DELTA, act_s, ns, act_p)
                if na == 0:
                    res = 1
                    break
                for t in range(pstart[k], pstart[k] + pcount[k]):
                    r = _triangle(t, zero, tw, tr, vw, faces, Ao, bo, act_p, na, M, pvo)
                    if r == -1 and _edge_separated(t, vw, faces, pvo):
                        r = 0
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


@njit(cache=True, nogil=True)
def _move(  # pragma: no cover - compiled
    A: np.ndarray, b: np.ndarray, pv: np.ndarray, Rj: np.ndarray, pj: np.ndarray, Ao: np.ndarray, bo: np.ndarray, pvo: np.ndarray
) -> None:
    """The part {A x <= b} with vertices pv (hand frame) at pose (Rj, pj), in the object frame: Ao = A Rj^T, bo = b + Ao pj, pvo = pj + Rj pv."""
    for i in range(A.shape[0]):
        s = 0.0
        for r in range(3):
            a = A[i, 0] * Rj[r, 0] + A[i, 1] * Rj[r, 1] + A[i, 2] * Rj[r, 2]
            Ao[i, r] = a
            s += a * pj[r]
        bo[i] = b[i] + s
    for v in range(pv.shape[0]):
        for r in range(3):
            pvo[v, r] = pj[r] + Rj[r, 0] * pv[v, 0] + Rj[r, 1] * pv[v, 1] + Rj[r, 2] * pv[v, 2]


@njit(cache=True, nogil=True)
def _ball_hits(  # pragma: no cover - compiled
    P: np.ndarray,
    R: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    grid: np.ndarray,
    lo: np.ndarray,
    g: float,
    shape: np.ndarray,
    slack: float,
) -> np.ndarray:
    """(n,) bool per pose (P (n,3), R (n,3,3)): some inscribed ball (hand-frame centres (B,3), radii (B,))
    provably holds a surface sample by the distance grid alone, D(node) + slack <= radius (the hit half
    of :meth:`CertifiedFilter._hits`; what it leaves undecided goes to the triangle certificates)."""
    n, B = P.shape[0], centres.shape[0]
    hit = np.zeros(n, np.bool_)
    sy, sz = shape[1] * shape[2], shape[2]
    inv = 1.0 / g
    for j in range(n):
        Rj = R[j]
        for k in range(B):
            idx = 0
            ok = True
            for r in range(3):
                w = P[j, r] + Rj[r, 0] * centres[k, 0] + Rj[r, 1] * centres[k, 1] + Rj[r, 2] * centres[k, 2]
                i = np.rint((w - lo[r]) * inv)
                if i < 0 or i >= shape[r]:
                    ok = False
                    break
                idx += int(i) * (sy if r == 0 else (sz if r == 1 else 1))
            if ok and grid[idx] + slack <= radii[k]:
                hit[j] = True
                break
    return hit


@njit(cache=True, nogil=True)
def _edge_separated(t: int, vw: np.ndarray, faces: np.ndarray, pv: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Every part vertex (pv (V,3), object frame) lies more than DELTA beyond one edge of triangle t, along the
    in-plane outward normal of that edge (the triangle's other separating axes: n x e)."""
    q = (faces[t, 0], faces[t, 1], faces[t, 2])
    a, b, c = vw[q[0]], vw[q[1]], vw[q[2]]
    e1 = b - a
    e2 = c - a
    n = np.array([e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]])
    for k in range(3):
        u, v, w = vw[q[k]], vw[q[(k + 1) % 3]], vw[q[(k + 2) % 3]]
        e = v - u
        m = np.array([e[1] * n[2] - e[2] * n[1], e[2] * n[0] - e[0] * n[2], e[0] * n[1] - e[1] * n[0]])
        ln = np.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
        if ln == 0:
            return False
        m /= ln
        d = m[0] * u[0] + m[1] * u[1] + m[2] * u[2]
        if m[0] * w[0] + m[1] * w[1] + m[2] * w[2] > d:  # orient m away from the third vertex
            m = -m
            d = -d
        lo = np.inf
        for i in range(pv.shape[0]):
            x = m[0] * pv[i, 0] + m[1] * pv[i, 1] + m[2] * pv[i, 2]
            if x < lo:
                lo = x
            if lo <= d + DELTA:
                break
        if lo > d + DELTA:
            return True
    return False
