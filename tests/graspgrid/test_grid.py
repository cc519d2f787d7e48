"""Position lattice bounds, grasp-id bijection, grid-spec hashing and chunk decoding."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from graspgrid.errors import ChunkRangeError, SpecError
from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.geometry.grid import GridPlan, GridSpec, position_bounds
from graspgrid.geometry.so3 import so3_grid
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.grippers.builtins import franka_panda
from graspgrid.objects.catalog import resolve_object

BOX_BOUNDS = np.array([[-0.025, -0.025, -0.05], [0.025, 0.025, 0.05]])


@pytest.fixture(scope="module")
def box_obj():
    return resolve_object("builtin:box")


@pytest.fixture(scope="module")
def plan():
    return GridPlan.build(BOX_BOUNDS, GridSpec(step=0.01, so3_level=1, chunk_size=1000))


# ----------------------------------------------------------------- spec


def test_spec_hash_is_stable_and_sensitive():
    a = GridSpec(step=0.005, so3_level=3, chunk_size=1000)
    assert a.content_hash() == GridSpec(step=0.005, so3_level=3, chunk_size=1000).content_hash()
    assert a.content_hash() == GridSpec.from_dict(json.loads(json.dumps(a.to_dict()))).content_hash()
    others = [
        GridSpec(step=0.01, so3_level=3, chunk_size=1000),
        GridSpec(step=0.005, so3_level=2, chunk_size=1000),
        GridSpec(step=0.005, so3_level=3, chunk_size=999),
    ]
    assert len({a.content_hash(), *(o.content_hash() for o in others)}) == 4
    assert a.to_dict()["gripper_hash"] == franka_panda().content_hash()


def test_spec_hash_is_pinned():
    """The hash is part of every results path: it must not drift between releases unless the schema bumps."""
    assert GridSpec().to_dict() == {
        "schema": 1,
        "step": 0.005,
        "so3_level": 3,
        "chunk_size": 131072,
        "gripper": "franka_panda",
        "gripper_hash": franka_panda().content_hash(),
        "so3_convention": "yershova",
    }


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"step": 0.0001}, "step"),
        ({"step": 1.0}, "step"),
        ({"step": float("nan")}, "step"),
        ({"so3_level": 9}, "so3_level"),
        ({"so3_level": 1.5}, "so3_level"),
        ({"chunk_size": 0}, "chunk_size"),
        ({"chunk_size": 1 << 30}, "chunk_size"),
        ({"gripper": "nope"}, "gripper"),
    ],
)
def test_spec_bounds(kwargs, match):
    with pytest.raises(SpecError, match=match):
        GridSpec(**kwargs)


# ----------------------------------------------------------------- ids


def test_ids_are_a_bijection(plan):
    ids = np.arange(plan.total)
    o, ijk = plan.decode(ids)
    np.testing.assert_array_equal(plan.encode(o, ijk), ids)
    # every (orientation, lattice point) pair appears once
    assert len(np.unique(np.column_stack([o, ijk]), axis=0)) == plan.total
    # each orientation's points fill exactly its index box
    for oi in (0, 17, plan.num_orientations - 1):
        pts = ijk[o == oi]
        assert len(pts) == np.prod(plan.hi[oi] - plan.lo[oi] + 1)
        np.testing.assert_array_equal(pts.min(0), plan.lo[oi])
        np.testing.assert_array_equal(pts.max(0), plan.hi[oi])


def test_decode_rejects_ids_outside_the_grid(plan):
    with pytest.raises(ChunkRangeError):
        plan.decode(np.array([plan.total]))
    with pytest.raises(ChunkRangeError):
        plan.decode(np.array([-1]))
    with pytest.raises(ChunkRangeError):
        plan.encode(np.array([0]), plan.hi[:1] + 1)


def test_chunks_tile_the_id_range(plan):
    seen = []
    for k in range(plan.num_chunks):
        c = plan.chunk(k)
        assert c.index == k and len(c) <= plan.spec.chunk_size
        seen.append(c.ids)
    allids = np.concatenate(seen)
    np.testing.assert_array_equal(allids, np.arange(plan.total))
    for bad in (-1, plan.num_chunks, 1.0, True):
        with pytest.raises(ChunkRangeError):
            plan.chunk(bad)


def test_chunk_poses_match_grid_definition(plan):
    c = plan.chunk(3)
    q = so3_grid(plan.spec.so3_level)
    np.testing.assert_array_equal(c.quats, q[c.orientation])
    lattice = c.positions / plan.spec.step
    np.testing.assert_allclose(lattice, np.round(lattice), atol=1e-9)


def _chunk_digest_code(level: int, step: float, chunk_size: int, k: int) -> str:
    return (
        "import hashlib, numpy as np\n"
        "from graspgrid.geometry.grid import GridPlan, GridSpec\n"
        f"b = np.array({BOX_BOUNDS.tolist()})\n"
        f"p = GridPlan.build(b, GridSpec(step={step}, so3_level={level}, chunk_size={chunk_size}))\n"
        f"c = p.chunk({k})\n"
        "h = hashlib.sha256()\n"
        "[h.update(np.ascontiguousarray(a).tobytes()) for a in (c.ids, c.orientation, c.positions, c.quats)]\n"
        "print(p.total, h.hexdigest())\n"
    )


def test_chunk_decoding_is_identical_in_another_process():
    code = _chunk_digest_code(3, 0.005, 50_000, 777)
    ns: dict = {}
    local = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    again = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(code, ns)
    assert local == again == buf.getvalue()
    assert int(local.split()[0]) > 10**8  # a real 5 mm / L=3 grid


# ----------------------------------------------------------------- bound


def test_bound_is_the_minkowski_difference(plan):
    """Per orientation, the bound is where the rotated closing-region AABB meets the object AABB."""
    g = franka_panda()
    q = so3_grid(1)
    lo, hi = position_bounds(BOX_BOUNDS, q, g)
    R = quat_to_matrix(q)
    corners = np.einsum("oij,cj->oci", R, g.closing_region.corners())
    np.testing.assert_allclose(lo, BOX_BOUNDS[0] - corners.max(1), atol=2e-6)
    np.testing.assert_allclose(hi, BOX_BOUNDS[1] - corners.min(1), atol=2e-6)
    # the per-orientation bound is much smaller than the orientation-free sphere bound
    r = np.linalg.norm(g.closing_region.corners(), axis=1).max()
    sphere_box = np.prod((BOX_BOUNDS[1] - BOX_BOUNDS[0]) / 0.01 + 2 * r / 0.01)
    assert plan.positions_per_orientation().mean() < 0.5 * sphere_box


@pytest.mark.parametrize("which", ["builtin:box", "ycb:025_mug"])
def test_no_feasible_pose_lies_just_outside_the_bound(which, request):
    """Random orientations, lattice points one step outside the bound on one axis: the closing region
    never holds object volume there, so no such pose is feasible (some are collisions: the palm can still hit)."""
    obj = resolve_object("builtin:box") if which == "builtin:box" else request.getfixturevalue("ycb_object")("025_mug")
    spec = GridSpec(step=0.005, so3_level=3, chunk_size=1 << 20)
    plan = GridPlan.build(obj.bounds, spec)
    f = FeasibilityFilter(obj, franka_panda())
    rng = np.random.default_rng(11)
    o = rng.integers(0, plan.num_orientations, 4000)
    lo, hi = plan.lo[o], plan.hi[o]
    ijk = rng.integers(lo, hi + 1)
    axis = rng.integers(0, 3, len(o))
    side = rng.integers(0, 2, len(o)).astype(bool)
    ijk[np.arange(len(o)), axis] = np.where(side, hi[np.arange(len(o)), axis] + 1, lo[np.arange(len(o)), axis] - 1)
    q = so3_grid(3)[o]
    assert not f.closing_region_nonempty(ijk * spec.step, q).any()
    outside = f.classify(ijk * spec.step, q)
    assert not np.any(outside == Outcome.FEASIBLE)
    assert np.any(outside == Outcome.EMPTY) and np.any(outside == Outcome.COLLISION)
    # ... while the boundary layer just inside does hold non-empty poses: the bound is not loose
    ijk_in = ijk.copy()
    ijk_in[np.arange(len(o)), axis] = np.where(side, hi[np.arange(len(o)), axis], lo[np.arange(len(o)), axis])
    assert np.mean(f.closing_region_nonempty(ijk_in * spec.step, q)) > 0.001


def test_continuous_poses_outside_the_bound_are_empty(box_obj):
    """Off-lattice positions just beyond the analytic bound (by 0.1 mm) hold nothing either."""
    g = franka_panda()
    rng = np.random.default_rng(5)
    q = so3_grid(2)[rng.integers(0, 4608, 3000)]
    lo, hi = position_bounds(box_obj.bounds, q, g)
    p = rng.uniform(lo, hi)
    axis = rng.integers(0, 3, len(q))
    side = rng.integers(0, 2, len(q)).astype(bool)
    n = np.arange(len(q))
    p[n, axis] = np.where(side, hi[n, axis] + 1e-4, lo[n, axis] - 1e-4)
    f = FeasibilityFilter(box_obj, g)
    assert not f.closing_region_nonempty(p, q).any()
    assert not np.any(f.classify(p, q) == Outcome.FEASIBLE)
