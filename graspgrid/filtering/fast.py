"""Fast exact feasibility filter: bulk certificates per orientation, FCL only on a thin band.

:class:`FastFeasibilityFilter` returns, for every pose, exactly what
:class:`graspgrid.filtering.exact.FeasibilityFilter` (the *reference*) returns. Equality holds by
construction: a box is decided in bulk only when a certificate proves what the
reference will answer; every other box ("the band") gets the reference's own FCL call
on the same FCL objects with bit-identical transforms.

Definitions (the reference's semantics)
---------------------------------------
For one gripper part ``B`` (closing region, palm, finger: an axis-aligned box or a convex
polytope in the hand frame) at a pose, the reference's ``intersects(B)`` is

    FCL(B vs the surface triangles) OR contains(centre of B) OR (mesh vertex 0 in B),

(the centre of a convex part is the mean of its vertices, an interior point). A convex
part is certified through axis-aligned boxes (:meth:`ConvexPart.inner_boxes`, inside it,
for *hit*; :meth:`ConvexPart.cover_boxes`, whose union holds it, for *clear*), one per slab
along its longest axis; a box part is its own inner and cover box.

and the outcome is ``collision`` if intersects(part) for some part (collision takes
precedence), else ``feasible`` if intersects(region), else ``empty``. Touching counts
as intersecting as far as FCL resolves it: FCL has its own tolerance for grazing
contacts (~1e-6 m). This filter never decides a box in bulk whose distance to the
surface is within ``DELTA`` (20 µm) of zero, so that tolerance cannot make them differ:
grazing boxes always go to FCL.

Certificates (per orientation, in the hand frame)
-------------------------------------------------
The surface is sampled by the vertices ``V`` of a midpoint subdivision of the mesh
(every edge <= ``h``): each sample is a point of the surface, and every surface point
is within ``cover = 0.6 h`` (>= h/sqrt(3)) of a sample. For one orientation ``R`` the
samples are rotated once, ``W = R^T V``, and their occupied cells (edge ``a``) go into
a 3-D summed-area table (integral image); a pose at position ``p`` puts the object's
surface at ``W - R^T p``, so "samples inside B" is an axis-aligned box query, 8 table
look-ups, for every lattice position at once (:mod:`graspgrid.filtering.sat`).

* **hit**: a sample lies in a cell wholly inside ``B`` (an inner box of it) shrunk by ``DELTA``. That
  surface point is at depth >= DELTA inside B, so FCL reports contact: intersects.
* **clear**: no sample lies in any cell meeting ``B`` (each cover box of it) grown by ``cover + DELTA``. Then
  no surface point is within DELTA of B (FCL: no contact; vertex 0 is a surface point,
  so not in B) and B is wholly inside or wholly outside the solid; intersects =
  contains(centre of B). That is read from an object-frame label grid: connected
  components of surface-free cells, one ``mesh.contains`` call per component (the
  reference's own containment test where the centre's cell is not certified).
* **group clear**: the bounding box ``U`` of several boxes (all parts and the region; then
  the fingers and the region) is *clear* as above. Then so is every box in it, and ``U``
  (connected, off the surface) lies wholly inside or outside the solid, so every box
  centre is on the side of U's centre: all of them intersect (collision) or none does.
  Collision does not depend on the order in which parts are tested: all hit tests (each
  followed by the group test of the boxes left) come first, then the parts' clear tests.
* otherwise (the band, ~1-1.5 % of poses per box, ~3-6 % per convex part on YCB objects): for a
  convex part, exact per-triangle certificates against its face planes
  (:class:`~graspgrid.filtering.polytope.ConvexBandCertifier`: a triangle point ``DELTA`` deep in
  the part is a hit; every triangle ``DELTA`` off it is clear) decide ~95 % of it; what is left,
  and the band of box parts, gets FCL as the reference does (the run's rotation is set once and
  only translations change: the same transforms).

Defaults: a = h = 1.5 mm (a = diagonal / 160 where the bounding-box diagonal exceeds 0.24 m). Poses are grouped
into runs of one orientation (grid chunks are orientation-major); runs shorter than
MIN_GROUP go to the reference as they are.

Units: metres; quaternions (w, x, y, z); poses are the hand frame (ACRONYM
convention, approach +z, fingers along ±x) in the object frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise

import fcl
import numpy as np
import trimesh
from scipy import ndimage

from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.filtering.polytope import ConvexBandCertifier
from graspgrid.filtering.sat import SummedAreaTable as _SummedAreaTable
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.description import Box, ConvexPart, GripperDescription, Part
from graspgrid.objects.mesh import GraspObject

DELTA = 2e-5  # m, margin kept from every grazing contact (>> FCL's ~1e-6 m tolerance)
DEFAULT_CELL = 0.0015  # m, summed-area-table cell edge a
DEFAULT_SAMPLE_EDGE = 0.0015  # m, subdivision edge h of the surface samples
LABEL_CELL = 0.002  # m, cell edge of the object-frame inside/outside label grid
COVER_FACTOR = 0.578  # >= 1/sqrt(3): covering radius of a triangle by its vertices / its longest edge
MIN_GROUP = 48  # runs of one orientation with fewer poses go straight to the reference
MAX_CELLS_PER_AXIS = 160  # cell edge >= (bounding-box diagonal) / this
REST_UNION_TESTS = 2  # clear tests of the bounding box of the boxes still to test, before parts 0 .. this - 1


@dataclass
class FilterStats:
    """Counters of how poses were decided (box tests, summed over calls)."""

    poses: int = 0
    reference_poses: int = 0  # poses of small orientation groups sent wholly to the reference
    box_tests: int = 0  # (pose, box) pairs examined in bulk
    union_clear: int = 0  # poses decided by the clear test of the bounding box of the boxes left to test
    triangle_certified: int = 0  # (pose, convex part) pairs of the band decided by the triangle certificates
    band: dict[str, int] = field(default_factory=dict)  # per box name: (pose, box) pairs sent to the reference

    def band_total(self) -> int:
        return int(sum(self.band.values()))


class FastFeasibilityFilter:
    """Same API and outcomes as :class:`FeasibilityFilter`, much faster on grid chunks.

    obj, gripper : as for the reference.
    cell : summed-area-table cell edge [m]; sample_edge : surface sample spacing [m].
    reference : an existing reference filter of the same object/gripper to reuse.
    Not thread-safe (like the reference).
    """

    def __init__(
        self,
        obj: GraspObject,
        gripper: GripperDescription,
        *,
        cell: float = DEFAULT_CELL,
        sample_edge: float = DEFAULT_SAMPLE_EDGE,
        reference: FeasibilityFilter | None = None,
    ):
        self.obj = obj
        self.gripper = gripper
        self.ref = reference if reference is not None else FeasibilityFilter(obj, gripper)
        mesh = obj.mesh
        # Large objects get coarser cells so tables stay ~MAX_CELLS_PER_AXIS^3 (YCB objects keep the defaults).
        diag = float(np.linalg.norm(obj.extents))
        self.cell = max(float(cell), diag / MAX_CELLS_PER_AXIS)
        sample_edge = max(float(sample_edge), self.cell)
        v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=sample_edge)
        edges = v[f[:, [1, 2, 0]]] - v[f]
        self.h = float(np.sqrt((edges**2).sum(-1)).max())  # longest edge of the subdivision
        # every point of a triangle is within (longest edge)/sqrt(3) of one of its vertices
        self.cover = COVER_FACTOR * self.h
        self._samples = np.ascontiguousarray(v, np.float64)
        self._samples_t = np.ascontiguousarray(self._samples.T)
        self._labels = _LabelGrid(mesh, self._samples, self.h, self.ref)
        convex = [p for p in gripper.collision_parts if isinstance(p, ConvexPart)]
        self._triangles = ConvexBandCertifier(mesh) if convex else None
        for part in convex:
            part.inner_boxes(), part.cover_boxes()  # their LPs now, not at the first orientation
            self._triangles.prepare(part)  # type: ignore[union-attr]
        self._region = gripper.closing_region
        self._parts = gripper.collision_parts
        # _rest_union[k]: bounding box of parts k.. and the region (None where not worth a test);
        # Box.from_bounds rounds to 1e-12 m, covered by the 1e-9 m added to every growth.
        self._rest_union = []
        for k in range(len(self._parts)):
            boxes = (*self._parts[k:], self._region)
            lo, hi = np.min([b.lo for b in boxes], 0), np.max([b.hi for b in boxes], 0)
            self._rest_union.append(Box.from_bounds("rest", tuple(lo), tuple(hi)) if k < REST_UNION_TESTS else None)
        self._grow = self.cover + DELTA + 1e-9
        self.stats = FilterStats()

    # ------------------------------------------------------------------ api

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """Outcome per pose, identical to :meth:`FeasibilityFilter.classify`.

        positions (N,3) [m] and quats (N,4) (w,x,y,z): hand frame in the object frame.
        Returns (N,) uint8 :class:`~graspgrid.filtering.exact.Outcome` codes.
        """
        positions = np.asarray(positions, np.float64).reshape(-1, 3)
        quats = np.asarray(quats, np.float64).reshape(-1, 4)
        n = len(positions)
        out = np.full(n, Outcome.EMPTY, dtype=np.uint8)
        if n == 0:
            return out
        self.stats.poses += n
        # Grid chunks are orientation-major: split into runs of one (bitwise equal) quaternion.
        d = np.ascontiguousarray(quats[1:] != quats[:-1])  # (N-1,4) bool: 4 bytes a row, read as one uint32
        change = np.flatnonzero(d.view(np.uint32)[:, 0]) + 1
        starts = np.concatenate(([0], change, [n]))
        small = []
        for s0, s1 in pairwise(starts):
            if s1 - s0 < MIN_GROUP:
                small.append(np.arange(s0, s1))
            else:
                out[s0:s1] = self._classify_orientation(positions[s0:s1], quats[s0:s1])
        if small:
            idx = np.concatenate(small)
            self.stats.reference_poses += len(idx)
            out[idx] = self.ref.classify(positions[idx], quats[idx])
        return out

    def classify_matrices(self, T: np.ndarray) -> np.ndarray:
        """Like :meth:`classify` for (N,4,4) hand poses in the object frame."""
        from graspgrid.geometry.transforms import matrices_to_poses

        p, q = matrices_to_poses(np.asarray(T))
        return self.classify(p, q)

    # ------------------------------------------------------------- internals

    def _classify_orientation(self, P: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """Outcomes of poses P (n,3) [m] that all share one orientation (quats (n,4), equal rows).

        Collision takes precedence and the outcome does not depend on the order in which parts
        are tested, so the cheapest order is used: for each part k its hit certificate, then a clear
        test of the bounding box of parts k.. and the region (where it keeps clear of the surface,
        so do they, and being connected it lies wholly inside or outside the solid: all their
        centres are on the side of its centre); then each part's clear certificate where it is
        still undecided. The reference's FCL call decides each part's band, then the region.
        """
        n = len(P)
        R = quat_to_matrix(quats[:1])[0]  # the reference's rotation, bit for bit
        table = _SummedAreaTable(self._samples_t, R, self.cell)  # samples in the hand frame
        X = table.shifts(P)  # (3,n): R^T p, the pose's shift of the object in the hand frame, in cells
        out = np.full(n, Outcome.EMPTY, dtype=np.uint8)
        ref, st = self.ref, self.stats
        grow = self._grow
        live = np.arange(n)  # poses for which no box is decided yet (other than by a hit)
        # Phase 1, hits first (the commonest certificate): part k's hit test, then the clear test
        # of the bounding box of parts k.. and the region. Poses it clears (outside) keep only
        # parts < k to decide: pending[k].
        pending = {}
        for k, part in enumerate(self._parts):
            if len(live) == 0:
                break
            Xl = X[:, live]
            st.box_tests += len(live)
            hit = self._part_hit(table, Xl, part)
            out[live[hit]] = Outcome.COLLISION
            live, Xl = live[~hit], Xl[:, ~hit]
            rest = self._rest_union[k]
            if rest is not None and len(live):
                st.box_tests += len(live)
                clear = ~table.any_outer(Xl, rest.lo - grow, rest.hi + grow)
                cl = live[clear]
                st.union_clear += len(cl)
                inside = self._centre_inside(rest, P[cl], R)
                out[cl[inside]] = Outcome.COLLISION  # else: none of them intersects
                pending[k] = cl[~inside]
                live = live[~clear]
        # Phase 2: each part's clear test on the poses where it is still undecided.
        band = []
        for k, part in enumerate(self._parts):
            todo = np.concatenate([live] + [idx for g, idx in pending.items() if g > k])
            todo = todo[out[todo] != Outcome.COLLISION]
            if len(todo) == 0:
                continue
            st.box_tests += len(todo)
            clear = self._part_clear(table, X[:, todo], part)
            cl = todo[clear]
            out[cl[self._centre_inside(part, P[cl], R)]] = Outcome.COLLISION
            band.append((k, part, todo[~clear]))
        live = live[out[live] != Outcome.COLLISION]
        for k, part, idx in band:
            idx = idx[out[idx] != Outcome.COLLISION]
            if len(idx):
                idx = idx[self._reference(part, ref.part_objects[k], P[idx], R)]
                out[idx] = Outcome.COLLISION
        # The closing region of the poses still undecided (collision-free so far: empty or feasible).
        live = live[out[live] != Outcome.COLLISION]
        if len(live):
            region = self._region
            Xl = X[:, live]
            st.box_tests += len(live)
            hit = table.any_inner(Xl, region.lo + DELTA, region.hi - DELTA)
            out[live[hit]] = Outcome.FEASIBLE
            live, Xl = live[~hit], Xl[:, ~hit]
            clear = ~table.any_outer(Xl, region.lo - self._grow, region.hi + self._grow)
            cl = live[clear]
            out[cl[self._centre_inside(region, P[cl], R)]] = Outcome.FEASIBLE
            amb = live[~clear]
            if len(amb):
                out[amb[self._reference(region, ref.region_object, P[amb], R)]] = Outcome.FEASIBLE
        return out

    def _part_hit(self, table: _SummedAreaTable, X: np.ndarray, part: Part) -> np.ndarray:
        """(m,) bool: a sample lies DELTA deep in one of the part's inner boxes (the box itself for a box)."""
        boxes = part.inner_boxes()
        hit = table.any_inner(X, boxes[0].lo + DELTA, boxes[0].hi - DELTA)
        for b in boxes[1:]:
            rest = np.flatnonzero(~hit)
            if len(rest) == 0:
                break
            hit[rest] = table.any_inner(X[:, rest], b.lo + DELTA, b.hi - DELTA)
        return hit

    def _part_clear(self, table: _SummedAreaTable, X: np.ndarray, part: Part) -> np.ndarray:
        """(m,) bool: no sample meets any of the part's cover boxes grown by cover + DELTA (the box itself for a box)."""
        boxes = part.cover_boxes()
        clear = ~table.any_outer(X, boxes[0].lo - self._grow, boxes[0].hi + self._grow)
        for b in boxes[1:]:
            ok = np.flatnonzero(clear)
            if len(ok) == 0:
                break
            clear[ok] = ~table.any_outer(X[:, ok], b.lo - self._grow, b.hi + self._grow)
        return clear

    def _reference(self, box: Part, co: fcl.CollisionObject, P: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The reference's intersects(box) at poses P (m,3) of rotation R (3,3): the band.

        The same FCL call as :meth:`FeasibilityFilter._intersects`, on the same objects
        with bit-identical transforms (centres computed by the same expression on a
        contiguous (m,3,3) rotation stack). Its KD-tree pre-pass is skipped (it only
        skips FCL where FCL would find no contact) and, where FCL finds no contact, the
        centre's containment is read from the label grid: the box then keeps clear of the
        surface, so its centre lies at least half the box's smallest edge from it.
        """
        Rs = np.ascontiguousarray(np.broadcast_to(R, (len(P), 3, 3)))
        centers = P + (Rs @ np.asarray(box.center))
        if isinstance(box, ConvexPart) and self._triangles is not None:
            # Convex parts: exact per-triangle certificates first (FCL on a convex part is costly).
            hit, clear = self._triangles.certify(box, R, P)
            result = hit.copy()
            cl = np.flatnonzero(clear)  # every triangle farther than DELTA: containment of the centre decides
            result[cl] = self._labels.contains(centers[cl])
            rest = np.flatnonzero(~(hit | clear))
            self.stats.triangle_certified += len(P) - len(rest)
            if len(rest):
                result[rest] = self._fcl(box, co, P[rest], Rs[rest], centers[rest])
            return result
        return self._fcl(box, co, P, Rs, centers)

    def _fcl(self, box: Part, co: fcl.CollisionObject, P: np.ndarray, Rs: np.ndarray, centers: np.ndarray) -> np.ndarray:
        """The reference's intersects(box) by its own FCL call, at poses P (m,3) of one rotation (Rs (m,3,3), centres (m,3))."""
        self.stats.band[box.name] = self.stats.band.get(box.name, 0) + len(P)
        ref = self.ref
        obj_co, request = ref.scene.object_co, ref.scene.request
        # One rotation for the whole run: setting it once and then only the translation leaves
        # the object's transform bit-identical to setTransform(Transform(Rs[j], centers[j])).
        # collide's return value comes from a fresh C++ result, so one Python result is reused.
        co.setRotation(Rs[0])
        res = fcl.CollisionResult()
        collide, set_t = fcl.collide, co.setTranslation
        hits = []
        for c in centers:
            set_t(c)
            hits.append(collide(co, obj_co, request, res))
        result = np.array(hits, dtype=np.int64) > 0
        free = np.flatnonzero(~result)
        if len(free):
            inside = self._labels.contains(centers[free])
            v_local = np.einsum("nji,nj->ni", Rs[free], ref.scene.probe_vertex - P[free])
            result[free] = inside | box.contains(v_local)
        return result

    def _centre_inside(self, box: Part, P: np.ndarray, R: np.ndarray) -> np.ndarray:
        """contains(centre of box) at poses P (m,3), rotation R (3,3), where the box keeps DELTA off the surface."""
        return self._labels.contains(P + R @ np.asarray(box.center))


class _LabelGrid:
    """Inside/outside of points that keep away from the surface, in the object frame.

    Cells (edge LABEL_CELL) holding a sample, and their 26 neighbours, may meet the
    surface (every surface point is within h <= the cell edge of a sample). The other
    cells form connected sets the surface does not cross: each is wholly inside or
    wholly outside the solid, decided by one containment test at a cell centre.
    Points in a possibly-surface cell go to the reference's containment test.
    """

    def __init__(self, mesh: trimesh.Trimesh, samples: np.ndarray, h: float, ref: FeasibilityFilter):
        lo, hi = np.asarray(mesh.bounds, np.float64)
        a = max(LABEL_CELL, h, float(np.max(hi - lo)) / MAX_CELLS_PER_AXIS)
        self.a = a
        self.ref = ref
        self.origin = lo - 2 * a
        n = np.floor((hi + 2 * a - self.origin) / a).astype(np.int64) + 1
        self.n = n
        occ = np.zeros(n, bool)
        ijk = np.floor((samples - self.origin) / a).astype(np.int64)
        occ[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
        surf = ndimage.binary_dilation(occ, structure=np.ones((3, 3, 3), bool))
        comp, ncomp = ndimage.label(~surf)  # 6-connected components of surface-free cells
        label = np.zeros(ncomp + 1, np.int8)  # 0: possibly surface -> ask the reference
        if ncomp:
            first = ndimage.minimum_position(comp, comp, index=np.arange(1, ncomp + 1))
            centres = self.origin + (np.asarray(first, np.float64).reshape(-1, 3) + 0.5) * a
            inside = ref.scene.contains(centres)
            label[1:] = np.where(inside, 1, -1)
        self.cell_label = label[comp]  # (n) int8: 1 inside, -1 outside, 0 unknown

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """(m,) bool for points (m,3) [m] that are farther than the cell diagonal from the surface."""
        ijk = np.floor((pts - self.origin) / self.a).astype(np.int64)
        o = (ijk < 0) | (ijk >= self.n)
        outside_grid = o[:, 0] | o[:, 1] | o[:, 2]
        res = np.zeros(len(pts), bool)
        ok = np.flatnonzero(~outside_grid)  # the grid covers the object's bounds: beyond it is outside
        lab = self.cell_label[ijk[ok, 0], ijk[ok, 1], ijk[ok, 2]]
        res[ok] = lab == 1
        unk = ok[lab == 0]
        if len(unk):
            res[unk] = self.ref.scene.contains(pts[unk])
        return res
