"""Fast exact feasibility filter: bulk certificates per orientation, FCL only on a thin band.

:class:`FastFeasibilityFilter` returns, for every pose, exactly what
:class:`graspgrid.filters.FeasibilityFilter` (the *reference*) returns. Equality holds by
construction: a box is decided in bulk only when a certificate proves what the
reference will answer; every other box ("the band") gets the reference's own FCL call
on the same FCL objects with bit-identical transforms.

Definitions (the reference's semantics)
---------------------------------------
For one gripper box ``B`` (closing region, palm, finger: axis-aligned in the hand frame)
at a pose, the reference's ``intersects(B)`` is

    FCL(B vs the surface triangles) OR contains(centre of B) OR (mesh vertex 0 in B),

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
look-ups, for every lattice position at once.

* **hit**: a sample lies in a cell wholly inside ``B`` shrunk by ``DELTA``. That
  surface point is at depth >= DELTA inside B, so FCL reports contact: intersects.
* **clear**: no sample lies in any cell meeting ``B`` grown by ``cover + DELTA``. Then
  no surface point is within DELTA of B (FCL: no contact; vertex 0 is a surface point,
  so not in B) and B is wholly inside or wholly outside the solid; intersects =
  contains(centre of B). That is read from an object-frame label grid: connected
  components of surface-free cells, one ``mesh.contains`` call per component (the
  reference's own containment test where the centre's cell is not certified).
* otherwise (the band, ~1-1.5 % of poses per box on YCB objects): FCL, as the reference.

Defaults: a = h = 1.5 mm (a = diagonal / 160 where the bounding-box diagonal exceeds 0.24 m). Poses are grouped
into runs of one orientation (grid chunks are orientation-major); runs shorter than
MIN_GROUP go to the reference as they are.

Units: metres; quaternions (w, x, y, z); poses are the hand frame (ACRONYM
convention, approach +z, fingers along ±x) in the object frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np
import trimesh
from scipy import ndimage

from .filters import FeasibilityFilter, Outcome
from .gripper import Box, GripperDescription
from .objects import GraspObject
from .transforms import quat_to_matrix

DELTA = 2e-5  # m, margin kept from every grazing contact (>> FCL's ~1e-6 m tolerance)
DEFAULT_CELL = 0.0015  # m, summed-area-table cell edge a
DEFAULT_SAMPLE_EDGE = 0.0015  # m, subdivision edge h of the surface samples
LABEL_CELL = 0.002  # m, cell edge of the object-frame inside/outside label grid
COVER_FACTOR = 0.6  # >= 1/sqrt(3): covering radius of a triangle by its vertices / its longest edge
MIN_GROUP = 48  # runs of one orientation with fewer poses go straight to the reference
MAX_CELLS_PER_AXIS = 160  # cell edge >= (bounding-box diagonal) / this


@dataclass
class FilterStats:
    """Counters of how poses were decided (box tests, summed over calls)."""

    poses: int = 0
    reference_poses: int = 0  # poses of small orientation groups sent wholly to the reference
    box_tests: int = 0  # (pose, box) pairs examined in bulk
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
        self._labels = _LabelGrid(mesh, self._samples, self.h, self.ref)
        self._region = gripper.closing_region
        self._parts = gripper.collision_parts
        self.stats = FilterStats()

    # ------------------------------------------------------------------ api

    def classify(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """Outcome per pose, identical to :meth:`FeasibilityFilter.classify`.

        positions (N,3) [m] and quats (N,4) (w,x,y,z): hand frame in the object frame.
        Returns (N,) uint8 :class:`~graspgrid.filters.Outcome` codes.
        """
        positions = np.asarray(positions, np.float64).reshape(-1, 3)
        quats = np.asarray(quats, np.float64).reshape(-1, 4)
        n = len(positions)
        out = np.full(n, Outcome.EMPTY, dtype=np.uint8)
        if n == 0:
            return out
        self.stats.poses += n
        # Grid chunks are orientation-major: split into runs of one (bitwise equal) quaternion.
        d = quats[1:] != quats[:-1]  # column-wise ORs: much faster than any(axis=1) on (N,4)
        change = np.flatnonzero(d[:, 0] | d[:, 1] | d[:, 2] | d[:, 3]) + 1
        starts = np.concatenate(([0], change, [n]))
        small = []
        for s0, s1 in zip(starts[:-1], starts[1:]):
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
        from .transforms import matrices_to_poses

        p, q = matrices_to_poses(np.asarray(T))
        return self.classify(p, q)

    # ------------------------------------------------------------- internals

    def _classify_orientation(self, P: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """Outcomes of poses P (n,3) [m] that all share one orientation (quats (n,4), equal rows)."""
        n = len(P)
        R = quat_to_matrix(quats[:1])[0]  # the reference's rotation, bit for bit
        table = _SummedAreaTable(self._samples @ R, self.cell)  # samples in the hand frame
        Q = table.to_cells(P @ R)  # (n,3): R^T p, the pose's shift of the object in the hand frame, in cells
        out = np.full(n, Outcome.EMPTY, dtype=np.uint8)
        ref = self.ref

        # Parts first (collision takes precedence): bulk certificates, then the
        # reference on each part's band, in the reference's part order.
        colliding = np.zeros(n, bool)
        band = []
        for k, part in enumerate(self._parts):
            todo = np.flatnonzero(~colliding)
            if len(todo) == 0:
                break
            hit, clear = self._certify(part, table, Q[todo])
            colliding[todo[hit]] = True
            cl = todo[clear]
            if len(cl):
                colliding[cl] = self._centre_inside(part, P[cl], R)
            band.append((k, part, todo[~hit & ~clear]))
        for k, part, idx in band:
            idx = idx[~colliding[idx]]
            if len(idx):
                colliding[idx] = self._reference(part, ref._part_cos[k], P[idx], R)
        out[colliding] = Outcome.COLLISION

        # The closing region of the collision-free poses.
        free = np.flatnonzero(~colliding)
        if len(free):
            hit, clear = self._certify(self._region, table, Q[free])
            holds = hit
            cl = np.flatnonzero(clear)
            if len(cl):
                holds[cl] = self._centre_inside(self._region, P[free[cl]], R)
            amb = np.flatnonzero(~hit & ~clear)
            if len(amb):
                holds[amb] = self._reference(self._region, ref._region_co, P[free[amb]], R)
            out[free[holds]] = Outcome.FEASIBLE
        return out

    def _reference(self, box: Box, co, P: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The reference's intersects(box) at poses P (m,3) of rotation R (3,3): the band.

        The same FCL call as :meth:`FeasibilityFilter._intersects`, on the same objects
        with bit-identical transforms (centres computed by the same expression on a
        contiguous (m,3,3) rotation stack). Its KD-tree pre-pass is skipped (it only
        skips FCL where FCL would find no contact) and, where FCL finds no contact, the
        centre's containment is read from the label grid: the box then keeps clear of the
        surface, so its centre lies at least half the box's smallest edge from it.
        """
        self.stats.band[box.name] = self.stats.band.get(box.name, 0) + len(P)
        Rs = np.ascontiguousarray(np.broadcast_to(R, (len(P), 3, 3)))
        centers = P + (Rs @ np.asarray(box.center))
        ref = self.ref
        obj_co, request = ref._obj_co, ref._request
        result = np.zeros(len(P), dtype=bool)
        for j in range(len(P)):
            co.setTransform(fcl.Transform(Rs[j], centers[j]))
            result[j] = fcl.collide(co, obj_co, request, fcl.CollisionResult()) > 0
        free = np.flatnonzero(~result)
        if len(free):
            inside = self._labels.contains(centers[free])
            v_local = np.einsum("nji,nj->ni", Rs[free], ref._probe_vertex - P[free])
            result[free] = inside | box.contains(v_local)
        return result

    def _certify(self, box: Box, table: "_SummedAreaTable", Qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(hit, clear) bool arrays for the box at shifts Qc (m,3, table cell units); see the module docstring.

        Rounding in these float64 index computations is ~1e-16 m, far inside DELTA.
        """
        self.stats.box_tests += len(Qc)
        lo, hi = box.lo, box.hi
        hit = table.any_inner(Qc, lo + DELTA, hi - DELTA)
        grow = self.cover + DELTA
        clear = ~hit
        if clear.any():
            clear[clear] = ~table.any_outer(Qc[clear], lo - grow, hi + grow)
        return hit, clear

    def _centre_inside(self, box: Box, P: np.ndarray, R: np.ndarray) -> np.ndarray:
        """contains(centre of box) at poses P (m,3), rotation R (3,3), where the box keeps DELTA off the surface."""
        return self._labels.contains(P + R @ np.asarray(box.center))


class _SummedAreaTable:
    """Occupied cells (edge ``a`` [m]) of points (m,3) [m] in axis-aligned boxes: a 3-D integral image."""

    def __init__(self, pts: np.ndarray, a: float):
        self.a = a
        self.origin = np.array([pts[:, 0].min(), pts[:, 1].min(), pts[:, 2].min()]) - a
        ijk = ((pts - self.origin) * (1.0 / a)).astype(np.int64)  # >= 1 (origin is one cell out)
        n = np.array([ijk[:, 0].max(), ijk[:, 1].max(), ijk[:, 2].max()]) + 2
        self.n = n
        flat = (ijk[:, 0] * n[1] + ijk[:, 1]) * n[2] + ijk[:, 2]
        # Occupancy (0/1): only "any point in the box" is ever asked. Box counts are computed
        # with wrap-around integer arithmetic, exact while the number of occupied cells fits
        # the type: uint16 when it does (half the memory traffic), int32 otherwise.
        counts = np.zeros(int(np.prod(n)), np.uint8)
        counts[flat] = 1
        dt = np.uint16 if int(counts.sum(dtype=np.int64)) < np.iinfo(np.uint16).max else np.int32
        counts = counts.reshape(n)
        S = np.zeros(n + 1, dt)  # S[i,j,k] = occupied cells in [0,i) x [0,j) x [0,k)
        np.cumsum(counts, axis=2, dtype=dt, out=S[1:, 1:, 1:])  # no promotion to int64
        for j in range(2, n[1] + 1):  # slice-wise running sums: faster than cumsum on outer axes
            S[:, j] += S[:, j - 1]
        for i in range(2, n[0] + 1):
            S[i] += S[i - 1]
        self.S = S.ravel()
        self.dims = n + 1

    def _count(self, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
        """Points in cells [i0, i1) (int (m,3) each, clipped here)."""
        n = self.n
        np.minimum(np.maximum(i0, 0, out=i0), n, out=i0)
        np.minimum(np.maximum(i1, i0, out=i1), n, out=i1)
        _, d1, d2 = self.dims
        S = self.S
        x0, y0, z0 = i0[:, 0] * (d1 * d2), i0[:, 1] * d2, i0[:, 2]
        x1, y1, z1 = i1[:, 0] * (d1 * d2), i1[:, 1] * d2, i1[:, 2]
        return (
            S[x1 + y1 + z1] - S[x0 + y1 + z1] - S[x1 + y0 + z1] - S[x1 + y1 + z0]
            + S[x0 + y0 + z1] + S[x0 + y1 + z0] + S[x1 + y0 + z0] - S[x0 + y0 + z0]
        )  # fmt: skip

    def to_cells(self, Q: np.ndarray) -> np.ndarray:
        """Hand-frame shifts Q (m,3) [m] in cell units of this table (origin removed)."""
        return (Q - self.origin) * (1.0 / self.a)

    def any_inner(self, Qc: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(m,) bool: some point lies in a cell wholly inside the box [Q + lo, Q + hi].

        Qc (m,3): shifts in cell units (:meth:`to_cells`); lo, hi (3,) [m]: box in the hand frame.
        """
        inv = 1.0 / self.a
        i0 = np.ceil(Qc + lo * inv).astype(np.int64)
        i1 = np.floor(Qc + hi * inv).astype(np.int64)
        return self._count(i0, i1) != 0

    def any_outer(self, Qc: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(m,) bool: some point lies in a cell that meets the box [Q + lo, Q + hi] (as any_inner)."""
        inv = 1.0 / self.a
        i0 = np.floor(Qc + lo * inv).astype(np.int64)
        i1 = np.floor(Qc + hi * inv).astype(np.int64) + 1
        return self._count(i0, i1) != 0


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
            inside = ref._contains(centres)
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
            res[unk] = self.ref._contains(pts[unk])
        return res
