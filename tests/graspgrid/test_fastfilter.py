"""The fast filter must return exactly the exact filter's outcome, pose for pose.

Real FCL, no mocks. Every comparison uses groups of >= MIN_GROUP poses per orientation,
so the fast path (not its small-group fallback to the reference) is what is tested;
``stats.reference_poses == 0`` checks that.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from graspgrid.filtering.exact import FeasibilityFilter, Outcome, outcome_counts
from graspgrid.filtering.fast import COVER_FACTOR, MIN_GROUP, FastFeasibilityFilter
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.geometry.transforms import xyzw_to_wxyz
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.objects.catalog import resolve_object
from graspgrid.objects.mesh import load_object

# The contact constructions below place object faces exactly on the faces of box parts (grazing to
# the last bit), so they use the box Panda; convex parts are covered pose for pose per gripper.
G = builtin_gripper("franka_panda_boxes")
IDENT = np.array([1.0, 0.0, 0.0, 0.0])


def _obj(mesh: trimesh.Trimesh, name: str):
    return load_object(trimesh.exchange.ply.export_ply(mesh, encoding="binary"), file_type="ply", name=name)


def _cup():
    """A thin-walled cup (1.5 mm walls and bottom), 7 cm across, 9 cm tall, built with manifold3d."""
    import manifold3d as m3

    outer = m3.Manifold.cylinder(0.09, 0.035, 0.035, 96)
    inner = m3.Manifold.cylinder(0.09, 0.0335, 0.0335, 96).translate((0.0, 0.0, 0.0015))
    mm = (outer - inner).to_mesh()
    return _obj(trimesh.Trimesh(mm.vert_properties[:, :3], mm.tri_verts), "cup")


def _plate():
    """A scissors-like thin plate: 16 x 5 cm, 2 mm thick (thinner than the fast filter's cells)."""
    return _obj(trimesh.creation.box(extents=(0.16, 0.05, 0.002)), "plate")


def _grid_orientations(obj, n, seed, level=3, step=0.005, gripper="franka_panda"):
    """(positions, quats) of all lattice positions of n random orientations of the grid."""
    plan = GridPlan.build(obj.bounds, GridSpec(step=step, so3_level=level, gripper=gripper))
    rng = np.random.default_rng(seed)
    ps, qs = [], []
    for o in rng.choice(plan.num_orientations, n, replace=False):
        _, p, q = plan.poses(np.arange(plan.offsets[o], plan.offsets[o + 1]))
        ps.append(p)
        qs.append(q)
    return np.concatenate(ps), np.concatenate(qs)


def _assert_same(obj, p, q, fast=None, exact=None):
    exact = exact or FeasibilityFilter(obj, G)
    fast = fast or FastFeasibilityFilter(obj, G, reference=exact)
    r = exact.classify(p, q)
    x = fast.classify(p, q)
    bad = np.flatnonzero(r != x)
    assert len(bad) == 0, f"{len(bad)} of {len(p)} poses disagree, e.g. {bad[:5]}: exact {r[bad[:5]]} vs fast {x[bad[:5]]}"
    return r, fast


# ------------------------------------------------------------------ synthetic objects


@pytest.mark.parametrize("make,n_orient", [(lambda: resolve_object("builtin:box"), 4), (_cup, 3), (_plate, 4)], ids=["box", "cup", "plate"])
@pytest.mark.parametrize(
    "gripper",
    [
        "franka_panda",
        "franka_panda_boxes",
        pytest.param("umi_gripper", marks=pytest.mark.slow),
        pytest.param("robotiq_2f85", marks=pytest.mark.slow),
    ],
)
def test_grid_orientations_agree_exactly(make, n_orient, gripper):
    obj, g = make(), builtin_gripper(gripper)
    p, q = _grid_orientations(obj, n_orient, seed=11, gripper=gripper)
    exact = FeasibilityFilter(obj, g)
    r, fast = _assert_same(obj, p, q, FastFeasibilityFilter(obj, g, reference=exact), exact)
    assert fast.stats.reference_poses == 0
    counts = outcome_counts(r)
    assert counts["collision"] > 0 and counts["empty"] > 0, counts


# the band (poses sent to FCL): convex parts are certified through boxes, then per triangle
BAND_LIMIT = {"franka_panda": 0.1, "franka_panda_boxes": 0.15}


@pytest.mark.parametrize("gripper", sorted(BAND_LIMIT))
def test_the_fast_path_decides_almost_everything_in_bulk(gripper):
    obj = _cup()
    p, q = _grid_orientations(obj, 2, seed=5)
    fast = FastFeasibilityFilter(obj, builtin_gripper(gripper))
    fast.classify(p, q)
    assert fast.stats.reference_poses == 0
    assert fast.stats.band_total() < BAND_LIMIT[gripper] * len(p), fast.stats


def _touching_offsets(touch: float) -> np.ndarray:
    """Positions along one axis around an exact touch: 0, ±1 ulp-ish, ±1e-7..1e-3 m, and the lattice-aligned value."""
    d = np.array([0.0, 1e-12, 1e-9, 1e-7, 1e-6, 5e-6, 2e-5, 1e-4, 1e-3, 2.5e-3])
    return np.unique(np.concatenate([touch + d, touch - d, [np.round(touch / 0.005) * 0.005]]))


def _grid_poses(xs, ys, zs, quat=IDENT):
    P = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    assert len(P) >= MIN_GROUP
    return P, np.tile(quat, (len(P), 1))


def test_grazing_contacts_on_a_box_at_exact_distances():
    """Pads, finger outer faces, fingertips and palm exactly on the faces of a lattice-aligned box."""
    # a 5 x 5 x 10 cm box with faces on the 5 mm lattice
    obj = _obj(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), "box")
    exact = FeasibilityFilter(obj, G)
    fast = FastFeasibilityFilter(obj, G, reference=exact)
    lf, rf, palm, region = G.left_finger, G.right_finger, G.palm[0], G.closing_region
    cases = [
        # right pad (x = -0.0399) on the box face x = -0.025 / left pad on x = +0.025
        (_touching_offsets(-0.025 - rf.hi[0]), [0.0, 0.004], [-0.05 - palm.hi[2] - 0.004, -0.1]),
        (_touching_offsets(0.025 - lf.lo[0]), [0.0, -0.003, 0.007], [-0.05 - palm.hi[2] - 0.004]),
        # left finger's outer face (x = 0.0664) on the face x = -0.025: finger grazes from outside
        (_touching_offsets(-0.025 - lf.hi[0]), [0.0, 0.01], [-0.05 - lf.lo[2] - 0.01, -0.08]),
        # fingertips (z = 0.1122) on the bottom face z = -0.05, hand below the box
        ([0.0, 0.02, 0.05], [0.0, 0.03], _touching_offsets(-0.05 - lf.hi[2])),
        # palm top (z = 0.066) on the bottom face (box held between the fingers)
        ([0.0, 0.005], [0.0, 0.02], _touching_offsets(-0.05 - palm.hi[2])),
        # closing region's side (y = +0.0089) on the face y = -0.025
        ([0.0, 0.01], _touching_offsets(-0.025 - region.hi[1]), [-0.05 - region.lo[2] + 0.01, 0.0]),
    ]
    seen = np.zeros(3, int)
    for xs, ys, zs in cases:
        P, Q = _grid_poses(xs, ys, zs)
        r, _ = _assert_same(obj, P, Q, fast=fast, exact=exact)
        seen += np.bincount(r, minlength=3)
    assert fast.stats.reference_poses == 0
    assert fast.stats.band_total() > 0  # the grazing poses did go through the band
    assert seen.min() > 0, seen  # collisions, grasps and empties around the contacts


def test_grazing_contacts_on_the_lattice():
    """Every 5 mm lattice position of a box whose faces sit exactly where pads, finger sides and
    fingertips land at lattice positions: thousands of touching (to the last bit or so) contacts."""
    from graspgrid.geometry.grid import position_bounds

    # faces where, at lattice positions, the pads (|x| = 0.0399), finger sides (|y| = 0.0105) and
    # fingertips (z = 0.1122) land: x = ±(0.0399 - 0.015), y = ±(0.03 - 0.0105), z = -0.15 + 0.1122
    fx, fy, fz = G.left_finger.lo[0] - 0.015, 0.03 - G.left_finger.hi[1], -0.15 + G.fingertip_z
    box = trimesh.creation.box(bounds=np.array([[-fx, -fy, fz], [fx, fy, 0.06]]))
    obj = _obj(box, "lattice_box")
    exact = FeasibilityFilter(obj, G)
    fast = FastFeasibilityFilter(obj, G, reference=exact)
    seen = np.zeros(3, int)
    for euler in ([0, 0, 0], [0, 0, 90], [180, 0, 0]):
        q = xyzw_to_wxyz(Rotation.from_euler("xyz", euler, degrees=True).as_quat())
        blo, bhi = position_bounds(obj.bounds, q[None], G)
        ijk = [np.arange(np.ceil(a / 0.005), np.floor(b / 0.005) + 1) for a, b in zip(blo[0], bhi[0])]
        P = 0.005 * np.stack(np.meshgrid(*ijk, indexing="ij"), -1).reshape(-1, 3)
        r, _ = _assert_same(obj, P, np.tile(q, (len(P), 1)), fast=fast, exact=exact)
        seen += np.bincount(r, minlength=3)
    assert fast.stats.reference_poses == 0 and fast.stats.band_total() > 0
    assert seen.min() > 0, seen


def test_grazing_contacts_rotated_90_degrees():
    """The same contacts with the hand rotated by multiples of 90° (exactly representable rotations)."""
    obj = _obj(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), "box")
    exact = FeasibilityFilter(obj, G)
    fast = FastFeasibilityFilter(obj, G, reference=exact)
    for euler in ([0, 0, 90], [180, 0, 0], [0, 90, 0], [90, 0, 90]):
        q = xyzw_to_wxyz(Rotation.from_euler("xyz", euler, degrees=True).as_quat())
        R = Rotation.from_euler("xyz", euler, degrees=True).as_matrix()
        # put the right pad's centre exactly on each face, approach through the object centre
        for face in ([0.025, 0, 0], [0, 0.025, 0], [0, 0, 0.05], [0, 0, -0.05]):
            pad = np.array([G.right_finger.hi[0], 0.0, G.tcp_z])
            base = np.asarray(face) - R @ pad
            d = _touching_offsets(0.0)
            P = base + np.stack(np.meshgrid(d, d[::3], [0.0, 0.002], indexing="ij"), -1).reshape(-1, 3)
            _assert_same(obj, P, np.tile(q, (len(P), 1)), fast=fast, exact=exact)
    assert fast.stats.reference_poses == 0


def test_fingers_and_gripper_wholly_inside_a_big_block():
    """No triangle near any part: the containment side of the definition, in bulk."""
    block = _obj(trimesh.creation.box(extents=(0.4, 0.4, 0.4)), "block")
    exact = FeasibilityFilter(block, G)
    fast = FastFeasibilityFilter(block, G, reference=exact)
    q = xyzw_to_wxyz(Rotation.random(3, random_state=0).as_quat())
    d = np.linspace(-0.06, 0.06, 7)
    for qi in q:
        P, Q = _grid_poses(d, d, d, qi)
        r, _ = _assert_same(block, P, Q, fast=fast, exact=exact)
        assert np.all(r == Outcome.COLLISION)
    # hand outside, fingers poking into the block's face z = -0.2 by 0..3 cm
    xs = np.linspace(-0.05, 0.05, 6)
    zs = -0.2 - G.fingertip_z + np.linspace(-0.005, 0.03, 12)
    P, Q = _grid_poses(xs, [0.0, 0.01], zs)
    r, _ = _assert_same(block, P, Q, fast=fast, exact=exact)
    assert set(np.unique(r)) == {Outcome.EMPTY, Outcome.COLLISION}
    assert fast.stats.reference_poses == 0


def test_object_wholly_inside_the_closing_region_or_the_palm():
    pebble = _obj(trimesh.creation.box(extents=(0.006, 0.006, 0.006)), "pebble")
    exact = FeasibilityFilter(pebble, G)
    fast = FastFeasibilityFilter(pebble, G, reference=exact)
    d = np.linspace(-0.003, 0.003, 5)
    for centre, expect in ((np.array([0.0, 0.0, G.tcp_z]), Outcome.FEASIBLE), (np.asarray(G.palm[0].center), Outcome.COLLISION)):
        P, Q = _grid_poses(-centre[0] + d, -centre[1] + d, -centre[2] + d)
        r, _ = _assert_same(pebble, P, Q, fast=fast, exact=exact)
        assert np.all(r == expect)
    assert fast.stats.reference_poses == 0


def test_small_groups_and_mixed_orientations_and_empty_input():
    obj = resolve_object("builtin:box")
    rng = np.random.default_rng(3)
    q = xyzw_to_wxyz(Rotation.random(300, random_state=3).as_quat())  # one pose per orientation
    p = rng.normal(scale=0.05, size=(300, 3)) - (Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix() @ [0, 0, G.tcp_z])
    _assert_same(obj, p, q)
    p2, q2 = _grid_orientations(obj, 2, seed=4)
    perm = rng.permutation(len(p2))  # interleaved orientations: runs shorter than MIN_GROUP
    _assert_same(obj, np.concatenate([p2, p2[perm]]), np.concatenate([q2, q2[perm]]))
    f = FastFeasibilityFilter(obj, G)
    assert f.classify(np.zeros((0, 3)), np.zeros((0, 4))).shape == (0,)


def test_triangle_covering_radius_bound():
    """Every point of a triangle is within COVER_FACTOR * (longest edge) of a vertex (the samples' guarantee)."""
    rng = np.random.default_rng(0)
    tri = rng.normal(size=(2000, 3, 3))
    tri[:500, 2] = tri[:500, 0] + 1e-3 * rng.normal(size=(500, 3)) + 0.5 * (tri[:500, 1] - tri[:500, 0])  # slivers
    longest = np.max(np.linalg.norm(tri - tri[:, [1, 2, 0]], axis=-1), axis=1)
    u = rng.uniform(size=(2000, 300, 2))
    u = np.where(u.sum(-1, keepdims=True) > 1, 1 - u, u)
    pts = tri[:, :1] + u[..., :1] * (tri[:, 1:2] - tri[:, :1]) + u[..., 1:] * (tri[:, 2:3] - tri[:, :1])
    dist = np.linalg.norm(pts[:, :, None] - tri[:, None], axis=-1).min(-1).max(-1)
    assert np.all(dist <= longest / np.sqrt(3) + 1e-12)
    assert 1 / np.sqrt(3) <= COVER_FACTOR


# ------------------------------------------------------------------ YCB objects


@pytest.mark.parametrize("name", ["025_mug", "035_power_drill", "024_bowl", "037_scissors"])
def test_ycb_grid_orientations_agree_exactly(ycb_object, name):
    obj = ycb_object(name)
    p, q = _grid_orientations(obj, 1, seed=21)
    _, fast = _assert_same(obj, p, q)
    assert fast.stats.reference_poses == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["025_mug", "035_power_drill", "024_bowl", "037_scissors"])
def test_ycb_grid_orientations_agree_exactly_many(ycb_object, name):
    obj = ycb_object(name)
    exact = FeasibilityFilter(obj, G)
    fast = FastFeasibilityFilter(obj, G, reference=exact)
    for seed in range(12):
        p, q = _grid_orientations(obj, 1, seed=100 + seed)
        _assert_same(obj, p, q, fast=fast, exact=exact)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["024_bowl", "037_scissors"])
def test_ycb_thin_walls_near_surface_poses(ycb_object, name):
    """Dense poses around the surface of thin-walled objects, in groups of one orientation each."""
    obj = ycb_object(name)
    exact = FeasibilityFilter(obj, G)
    fast = FastFeasibilityFilter(obj, G, reference=exact)
    pts, _ = trimesh.sample.sample_surface(obj.mesh, 40, seed=1)
    q = xyzw_to_wxyz(Rotation.random(40, random_state=1).as_quat())
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    d = np.linspace(-0.006, 0.006, 9)
    off = np.stack(np.meshgrid(d, d, d, indexing="ij"), -1).reshape(-1, 3)
    for pt, qi, Ri in zip(pts, q, R):
        for part in (G.left_finger, G.closing_region):
            base = pt - Ri @ np.asarray(part.center)
            P = base + off
            _assert_same(obj, P, np.tile(qi, (len(P), 1)), fast=fast, exact=exact)


# ------------------------------------------------------------------ the workers' default


def test_chunk_processor_uses_the_fast_filter_by_default_with_identical_chunks(tmp_path):
    from graspgrid.errors import SpecError
    from graspgrid.pipeline import ChunkProcessor

    obj = resolve_object("builtin:box")
    spec = GridSpec(step=0.01, so3_level=1, chunk_size=20_000)
    fast = ChunkProcessor(obj, spec)
    exact = ChunkProcessor(obj, spec, filter_kind="exact")
    assert isinstance(fast.filter, FastFeasibilityFilter)
    assert type(exact.filter) is FeasibilityFilter
    for k in (0, fast.plan.num_chunks // 2, fast.plan.num_chunks - 1):  # chunks straddle orientations
        c = fast.plan.chunk(k)
        np.testing.assert_array_equal(fast.filter.classify(c.positions, c.quats), exact.filter.classify(c.positions, c.quats))
        a, b = fast.process(k, tmp_path / "fast"), exact.process(k, tmp_path / "exact")
        assert a.counts == b.counts and a.rows == b.rows
    with pytest.raises(SpecError):
        ChunkProcessor(obj, spec, filter_kind="approximate")


def test_bounding_box_certificates_with_objects_in_the_gripper_gaps():
    """The clear tests of the bounding box of all boxes still to test (whole gripper, then fingers and
    region): a 1 cm cube inside those bounding boxes but outside every box, touching the palm, the
    fingers, the closing region and the bounding boxes' own faces at exact (lattice-aligned) distances."""
    cube = _obj(trimesh.creation.box(extents=(0.01, 0.01, 0.01)), "cube")
    exact = FeasibilityFilter(cube, G)
    fast = FastFeasibilityFilter(cube, G, reference=exact)
    lf, palm, region = G.left_finger, G.palm[0], G.closing_region
    h = 0.005  # the cube's half edge; with the identity orientation the cube's centre sits at -p in the hand frame
    cases = [
        # corner gap above the palm, beside the left finger: the cube's +x face on the plane x = palm.hi[0]
        # (the gripper bounding box's face), its -x face on the finger's outer face, its bottom on the palm
        (-(_touching_offsets(palm.hi[0] - h)), [0.0, 0.02], [-(palm.hi[2] + h + 0.01), -(palm.hi[2] + h)]),
        (-(_touching_offsets(lf.hi[0] + h)), [0.0, -0.015, 0.01], [-(palm.hi[2] + h + 0.01)]),
        ([-(palm.hi[0] - h - 0.01), -(lf.hi[0] + h + 0.005)], [0.0, 0.02], -(_touching_offsets(palm.hi[2] + h))),
        # between the fingers, below the pads: the cube's top on the region's bottom, its bottom on the palm top
        ([0.0, 0.01], [0.0, 0.015], -(_touching_offsets(region.lo[2] - h))),
        ([0.0, -0.02], [0.0, 0.03], -(_touching_offsets(palm.hi[2] + h))),
        # beside the fingers in y (the fingers' bounding box face y = lf.hi[1]) at pad height
        ([0.0, 0.05], -(_touching_offsets(lf.hi[1] + h)), [-G.tcp_z, -(lf.hi[2] - 0.001)]),
        # beyond the fingertips: the cube's bottom on the bounding box's top face z = fingertip_z
        ([0.0, 0.05, 0.09], [0.0, 0.02], -(_touching_offsets(G.fingertip_z + h))),
    ]
    seen = np.zeros(3, int)
    for xs, ys, zs in cases:
        P, Q = _grid_poses(xs, ys, zs)
        r, _ = _assert_same(cube, P, Q, fast=fast, exact=exact)
        seen += np.bincount(r, minlength=3)
    assert fast.stats.reference_poses == 0 and fast.stats.union_clear > 0 and fast.stats.band_total() > 0
    assert seen.min() > 0, seen
