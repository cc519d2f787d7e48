"""The dense SE(3) grasp grid of one object: lattice bounds, grasp ids and chunks.

A grasp of the grid is (orientation ``o`` of the level-L Hopf grid, lattice point
``p = step * (i, j, k)`` in the object frame, integers i, j, k). The lattice is
anchored at the object-frame origin, so every orientation shares the same lattice
points and grids of one object at the same step nest.

Bound (per orientation)
-----------------------
A pose can only pass the filters if object volume lies in the gripper's closing
region B (a box in the hand frame). With hand pose (R_o, p), B occupies
``p + R_o B``, and that can only meet the object if it meets the object's
axis-aligned bounding box [a, b]. Hence every admissible p lies in

    [a - max_c (R_o c), b - min_c (R_o c)],   c over the 8 corners of B,

per axis (an exact Minkowski difference of two axis-aligned boxes). Lattice points
outside it are provably ``empty``. Widening by ``BOUND_MARGIN`` keeps the bound
conservative under floating-point rounding.

Ids
---
Orientation ``o`` owns the index box ``lo_o..hi_o`` (inclusive, 3 axes) with
``n_o`` points. Grasp id = ``offset_o + ((i - lo_i) * ny + (j - lo_j)) * nz + (k - lo_k)``,
``offset`` the exclusive prefix sum of ``n_o``: a bijection between
[0, total) and (orientation, lattice point). Chunk k holds ids
[k * chunk_size, min((k + 1) * chunk_size, total)).

Everything here is a pure function of (object bounds, grid spec), computed with
element-wise float64 arithmetic, so any process on any machine decodes chunk k of
the same object and spec to the same poses. A :class:`GridPlan` is also small
(36,864 x 6 int32 at L = 3) and can be shipped to workers as is.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspgrid import validate
from graspgrid.errors import ChunkRangeError, SpecError
from graspgrid.geometry.so3 import CONVENTIONS, LEGACY, MAX_LEVEL, YERSHOVA, so3_grid, so3_grid_size
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.builtins import GRIPPER_ID, is_builtin
from graspgrid.grippers.description import DEFAULT_GRIPPER, GripperDescription
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver, gripper_ref_hash

GRID_SCHEMA_VERSION = 1
BOUND_MARGIN = 1e-6  # m, added on each side of the analytic bound
MIN_STEP, MAX_STEP = 0.001, 0.1  # m
MIN_CHUNK, MAX_CHUNK = 1, 1 << 24
DEFAULT_STEP = 0.005
DEFAULT_LEVEL = 3
DEFAULT_CHUNK_SIZE = 1 << 17  # 131,072 poses: a few seconds of filtering
PLAN_BLOCK = 1 << 16  # orientations per block of the bound computation: bounds its temporaries to ~25 MB
PLAN_BYTES_PER_ORIENTATION = 7 * 8 + 4 * 8  # lo, hi, offsets (int64) + the orientation's quaternion (float64)


@dataclass(frozen=True)
class GridSpec:
    """What the grid is, independent of the object.

    step : lattice spacing [m] (default 5 mm).
    so3_level : Hopf grid level L (72 * 8^L orientations; L = 3 is 7.5°).
    chunk_size : grasp ids per chunk.
    gripper : the gripper the bound and filters use: a built-in name or an uploaded gripper's id
        (its content hash). The geometry is found by a :class:`~graspgrid.grippers.resolver.GripperResolver`
        (:meth:`gripper_description`); building a spec looks nothing up but the built-in table.
    so3_convention : component order of the Hopf grid (:mod:`graspgrid.geometry.so3`): "yershova"
        (default, the paper's rotations) or "legacy" (specs stored without the field; their
        hashes are unchanged, so older results stay readable under their own hash).
    gripper_hash : the gripper's content hash; left empty it is filled in from the reference (a built-in's
        hash, an uploaded gripper's id), given it must match it.
    gripper_name : an uploaded gripper's name (required with an id: the stored dict records it, so a job
        says which gripper it was); empty for a built-in.
    """

    step: float = DEFAULT_STEP
    so3_level: int = DEFAULT_LEVEL
    chunk_size: int = DEFAULT_CHUNK_SIZE
    gripper: str = DEFAULT_GRIPPER
    so3_convention: str = YERSHOVA
    gripper_hash: str = ""
    gripper_name: str = ""

    def __post_init__(self) -> None:
        step = validate.number("step", self.step, MIN_STEP, MAX_STEP, plain=True, unit="m")
        validate.integer("so3_level", self.so3_level, 0, MAX_LEVEL, plain=True)
        validate.integer("chunk_size", self.chunk_size, MIN_CHUNK, MAX_CHUNK, plain=True)
        if self.so3_convention not in CONVENTIONS:
            raise SpecError(f"so3_convention must be one of {CONVENTIONS}, got {self.so3_convention!r}")
        object.__setattr__(self, "step", step)
        object.__setattr__(self, "gripper_hash", gripper_ref_hash(self.gripper, self.gripper_hash))
        if not isinstance(self.gripper_name, str):
            raise SpecError(f"gripper_name must be a string, got {self.gripper_name!r}")
        if is_builtin(self.gripper):
            if self.gripper_name not in ("", self.gripper):
                raise SpecError(f"gripper_name: a built-in gripper is named by itself, not {self.gripper_name!r}")
            object.__setattr__(self, "gripper_name", "")
        elif GRIPPER_ID.match(self.gripper) and not self.gripper_name:
            raise SpecError(f"gripper_name: the uploaded gripper {self.gripper!r} needs its name (GridSpec.for_gripper fills it in)")

    @classmethod
    def for_gripper(cls, gripper: str, grippers: GripperResolver = BUILTIN_GRIPPERS, **fields: Any) -> GridSpec:
        """A spec of ``gripper`` (a reference ``grippers`` resolves), its hash and name filled in from it."""
        desc = grippers.resolve(gripper)
        name = "" if is_builtin(gripper) else desc.name
        return cls(gripper=gripper, gripper_hash=desc.content_hash(), gripper_name=name, **fields)

    def gripper_description(self, grippers: GripperResolver = BUILTIN_GRIPPERS) -> GripperDescription:
        """The gripper's description from ``grippers`` (the built-ins only by default), checked against ``gripper_hash``."""
        return grippers.resolve(self.gripper, self.gripper_hash)

    def orientations(self) -> np.ndarray:
        """(72 * 8^L, 4) read-only quaternions (w,x,y,z): orientation index -> rotation."""
        return so3_grid(self.so3_level, self.so3_convention)

    def to_dict(self) -> dict:
        d = {
            "schema": GRID_SCHEMA_VERSION,
            "step": self.step,
            "so3_level": self.so3_level,
            "chunk_size": self.chunk_size,
            "gripper": self.gripper,
            "gripper_hash": self.gripper_hash,
        }
        if self.gripper_name:  # an uploaded gripper, named by its id: record its name too
            d["gripper_name"] = self.gripper_name
        if self.so3_convention != LEGACY:  # legacy specs keep the dict, hence the hash, they always had
            d["so3_convention"] = self.so3_convention
        return d

    @classmethod
    def from_dict(cls, d: dict) -> GridSpec:
        """Inverse of :meth:`to_dict`; a stored dict without ``so3_convention`` is a legacy grid.

        A built-in gripper's hash is taken from the built-in as it is now (as it always was: a stored grid of
        a built-in that changed since gets the new hash); an uploaded gripper keeps its stored id and name."""
        builtin = is_builtin(d["gripper"])
        return cls(
            step=d["step"],
            so3_level=d["so3_level"],
            chunk_size=d["chunk_size"],
            gripper=d["gripper"],
            so3_convention=d.get("so3_convention", LEGACY),
            gripper_hash="" if builtin else d.get("gripper_hash", ""),
            gripper_name="" if builtin else d.get("gripper_name", ""),
        )

    def content_hash(self) -> str:
        """Stable 16-hex-digit hash; changes when the grid, chunking or gripper geometry changes."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


@dataclass(frozen=True)
class Chunk:
    """A contiguous range of grasp ids with its decoded poses.

    ids (N,) int64; orientation (N,) int32 index into the SO(3) grid;
    positions (N,3) float64 [m], object frame; quats (N,4) float64 (w,x,y,z), hand in object frame.
    """

    index: int
    ids: np.ndarray
    orientation: np.ndarray
    positions: np.ndarray
    quats: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True)
class GridPlan:
    """The grid of one object under one spec: per-orientation lattice boxes and id offsets."""

    spec: GridSpec
    object_bounds: np.ndarray  # (2,3) [m]
    lo: np.ndarray = field(repr=False)  # (O,3) int64, inclusive lattice index bounds
    hi: np.ndarray = field(repr=False)  # (O,3) int64
    offsets: np.ndarray = field(repr=False)  # (O+1,) int64, offsets[o] = first id of orientation o

    @classmethod
    def build(cls, object_bounds: np.ndarray, spec: GridSpec, gripper: GripperDescription | None = None) -> GridPlan:
        """The plan (memory: :data:`PLAN_BYTES_PER_ORIENTATION` per orientation; check
        :func:`pose_count_bounds` first when the size is limited). ``gripper``: the spec's gripper's
        description (default: resolved among the built-ins)."""
        bounds = np.asarray(object_bounds, dtype=np.float64).reshape(2, 3)
        quats = spec.orientations()
        gripper = gripper or spec.gripper_description()
        lo = np.empty((len(quats), 3), dtype=np.int64)
        hi = np.empty((len(quats), 3), dtype=np.int64)
        for s in range(0, len(quats), PLAN_BLOCK):  # row-wise arithmetic: the same bits as one block
            lo_w, hi_w = position_bounds(bounds, quats[s : s + PLAN_BLOCK], gripper)
            lo[s : s + PLAN_BLOCK] = np.ceil(lo_w / spec.step)
            hi[s : s + PLAN_BLOCK] = np.floor(hi_w / spec.step)
        counts = np.prod(np.maximum(hi - lo + 1, 0), axis=1)
        offsets = np.zeros(len(quats) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        for a in (lo, hi, offsets):
            a.setflags(write=False)
        return cls(spec=spec, object_bounds=bounds, lo=lo, hi=hi, offsets=offsets)

    # --------------------------------------------------------------- sizes

    @property
    def num_orientations(self) -> int:
        return len(self.lo)

    @property
    def total(self) -> int:
        """Number of grasps (poses) in the grid."""
        return int(self.offsets[-1])

    @property
    def num_chunks(self) -> int:
        return -(-self.total // self.spec.chunk_size)

    def positions_per_orientation(self) -> np.ndarray:
        return np.diff(self.offsets)

    # --------------------------------------------------------------- ids

    def decode(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grasp ids (N,) -> (orientation index (N,) int32, lattice index (N,3) int64)."""
        ids = np.asarray(ids, dtype=np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.total):
            raise ChunkRangeError(f"grasp ids must be in [0, {self.total}), got [{ids.min()}, {ids.max()}]")
        o = np.searchsorted(self.offsets, ids, side="right") - 1
        local = ids - self.offsets[o]
        n = self.hi[o] - self.lo[o] + 1
        k = local % n[:, 2]
        rest = local // n[:, 2]
        j = rest % n[:, 1]
        i = rest // n[:, 1]
        ijk = np.stack([i, j, k], axis=1) + self.lo[o]
        return o.astype(np.int32), ijk

    def encode(self, orientation: np.ndarray, ijk: np.ndarray) -> np.ndarray:
        """(orientation (N,), lattice index (N,3)) -> grasp ids (N,) int64; raises if outside the grid."""
        o = np.asarray(orientation, dtype=np.int64)
        ijk = np.asarray(ijk, dtype=np.int64).reshape(-1, 3)
        if o.size and (o.min() < 0 or o.max() >= self.num_orientations):
            raise ChunkRangeError(f"orientation index out of [0, {self.num_orientations})")
        lo, hi = self.lo[o], self.hi[o]
        if np.any((ijk < lo) | (ijk > hi)):
            raise ChunkRangeError("lattice index outside the grid bound of its orientation")
        n = hi - lo + 1
        rel = ijk - lo
        return self.offsets[o] + (rel[:, 0] * n[:, 1] + rel[:, 1]) * n[:, 2] + rel[:, 2]

    def poses(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grasp ids -> (orientation (N,), positions (N,3) [m], quats (N,4) w,x,y,z)."""
        o, ijk = self.decode(ids)
        return o, ijk * self.spec.step, self.spec.orientations()[o]

    # --------------------------------------------------------------- chunks

    def chunk_range(self, k: int) -> tuple[int, int]:
        """[start, stop) grasp ids of chunk k."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < self.num_chunks:
            raise ChunkRangeError(f"chunk number must be an integer in [0, {self.num_chunks}), got {k!r}")
        start = int(k) * self.spec.chunk_size
        return start, min(start + self.spec.chunk_size, self.total)

    def chunk(self, k: int) -> Chunk:
        start, stop = self.chunk_range(k)
        ids = np.arange(start, stop, dtype=np.int64)
        o, pos, q = self.poses(ids)
        return Chunk(index=int(k), ids=ids, orientation=o, positions=pos, quats=q)


def pose_count_bounds(object_bounds: np.ndarray, spec: GridSpec, gripper: GripperDescription | None = None) -> tuple[int, int]:
    """(lower, upper) bounds on ``GridPlan.build(object_bounds, spec).total``, from arithmetic alone.

    No orientation is generated, so this answers in microseconds whatever the level: limits are
    checked with it before a plan is built. Per orientation R and axis i the admissible positions
    form an interval of length ``(b - a)_i + e_i + 2 BOUND_MARGIN``, where ``e_i = sum_j |R_ij| s_j``
    is the extent of the rotated closing region (edge lengths s). As row i of R is a unit vector,
    ``min_j s_j <= e_i <= |s|``; an interval of length L holds at least ``floor(L / step)`` and at
    most ``floor(L / step) + 1`` lattice points. Multiplied over the axes and by the orientations'
    count (72 * 8^L) that brackets the total.
    """
    a, b = np.asarray(object_bounds, dtype=np.float64).reshape(2, 3)
    size = np.asarray((gripper or spec.gripper_description()).closing_region.size, dtype=np.float64)
    n = so3_grid_size(spec.so3_level)
    lower = upper = n
    for extent in b - a:
        shortest = (float(extent) + float(size.min())) / spec.step
        longest = (float(extent) + float(np.linalg.norm(size)) + 2 * BOUND_MARGIN) / spec.step
        lower *= max(math.floor(shortest * (1 - 1e-9)), 0)  # a hair low: float rounding never lifts it above the truth
        upper *= math.floor(longest * (1 + 1e-9)) + 1
    return lower, upper


def position_bounds(object_bounds: np.ndarray, quats: np.ndarray, gripper: GripperDescription) -> tuple[np.ndarray, np.ndarray]:
    """Per-orientation box of hand positions whose closing region can meet the object's AABB.

    object_bounds (2,3) [m]; quats (O,4) w,x,y,z -> (lo (O,3), hi (O,3)) [m], widened by BOUND_MARGIN.
    """
    R = quat_to_matrix(quats)  # (O,3,3)
    corners = gripper.closing_region.corners()  # (8,3)
    # R @ c for each corner, element-wise (no BLAS) so the bits are machine-independent
    rc = (
        R[:, None, :, 0] * corners[None, :, 0, None]
        + R[:, None, :, 1] * corners[None, :, 1, None]
        + R[:, None, :, 2] * corners[None, :, 2, None]
    )  # (O,8,3)
    a, b = object_bounds
    lo = a - rc.max(axis=1) - BOUND_MARGIN
    hi = b - rc.min(axis=1) + BOUND_MARGIN
    return lo, hi
