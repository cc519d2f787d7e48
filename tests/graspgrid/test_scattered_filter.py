"""The scattered-pose filter (sampler poses) returns exactly the reference filter's outcome, pose for pose.

Real FCL, no mocks: every sampler configuration's candidates on synthetic objects for every built-in
gripper, grazing contacts constructed to the last bit, and (slow) >= 20,000 sampler poses per gripper
on a YCB object.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from graspgrid.filtering import make_filter
from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.filtering.scattered import ScatteredFilter
from graspgrid.geometry.transforms import xyzw_to_wxyz
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.objects.catalog import resolve_object
from graspgrid.objects.mesh import load_object
from graspgrid.samplers import CONFIGURATIONS, make_sampler

GRIPPERS = ("franka_panda", "franka_panda_boxes", "robotiq_2f85", "umi_gripper")


def _obj(mesh: trimesh.Trimesh, name: str):
    return load_object(trimesh.exchange.ply.export_ply(mesh, encoding="binary"), file_type="ply", name=name)


def _knob():
    """A small synthetic mesh: a 3 cm capsule fused with a 1 cm thick disc (curved, flat and thin features)."""
    cap = trimesh.creation.capsule(height=0.05, radius=0.015, count=[24, 24])
    disc = trimesh.creation.cylinder(radius=0.03, height=0.01, sections=48)
    return _obj(trimesh.boolean.union([cap, disc], engine="manifold"), "knob")


def _sampler_poses(obj, gripper, n_per_config: int, seed: int = 0):
    ps, qs = [], []
    for i, (name, params) in enumerate(CONFIGURATIONS.values()):
        p, q, _ = make_sampler(name, obj, gripper, seed=seed + i, params=params).candidates(n_per_config)
        ps.append(p)
        qs.append(q)
    return np.concatenate(ps), np.concatenate(qs)


def _assert_same(obj, gripper, p, q, filt=None, ref=None):
    ref = ref or FeasibilityFilter(obj, gripper)
    filt = filt or ScatteredFilter(obj, gripper, reference=ref)
    r = ref.classify(p, q)
    x = filt.classify(p, q)
    bad = np.flatnonzero(r != x)
    assert len(bad) == 0, f"{len(bad)} of {len(p)} poses disagree, e.g. {bad[:5]}: reference {r[bad[:5]]} vs scattered {x[bad[:5]]}"
    return r, filt


@pytest.mark.parametrize("make", [lambda: resolve_object("builtin:box"), _knob], ids=["box", "knob"])
@pytest.mark.parametrize("gripper", GRIPPERS)
def test_sampler_poses_agree_exactly(make, gripper):
    obj, g = make(), builtin_gripper(gripper)
    p, q = _sampler_poses(obj, g, 600)
    r, filt = _assert_same(obj, g, p, q)
    assert len(p) > 2500
    assert np.bincount(r, minlength=3).min() > 0  # feasible, empty and colliding poses all seen
    # the certificates decide nearly everything: the reference's FCL sees few part tests
    assert filt.stats["reference"] < 0.1 * len(p), filt.stats
    assert filt.stats["hit"] > 0 and filt.stats["clear"] > 0 and filt.certified > 0


def _touching(touch: float) -> np.ndarray:
    """Offsets around an exact touch: 0, ±1e-12 .. ±2.5e-3 m."""
    d = np.array([0.0, 1e-12, 1e-9, 1e-7, 1e-6, 5e-6, 2e-5, 1e-4, 1e-3, 2.5e-3])
    return np.unique(np.concatenate([touch + d, touch - d]))


@pytest.mark.parametrize("gripper", ["franka_panda_boxes", "franka_panda"])
def test_grazing_contacts_on_a_box(gripper):
    """Pads, outer finger faces, fingertips, palm and closing region exactly on the faces of a box,
    axis-aligned and rotated by multiples of 90°, and nudged by random small rotations."""
    g = builtin_gripper(gripper)
    obj = _obj(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), "box")
    ref = FeasibilityFilter(obj, g)
    filt = ScatteredFilter(obj, g, reference=ref)
    lf, rf, palm, region = g.left_finger, g.right_finger, g.palm[0], g.closing_region
    cases = [
        (_touching(-0.025 - rf.hi[0]), [0.0, 0.004], [-0.05 - palm.hi[2] - 0.004, -0.1]),
        (_touching(0.025 - lf.lo[0]), [0.0, -0.003], [-0.05 - palm.hi[2] - 0.004]),
        (_touching(-0.025 - lf.hi[0]), [0.0, 0.01], [-0.05 - lf.lo[2] - 0.01, -0.08]),
        ([0.0, 0.02, 0.05], [0.0, 0.03], _touching(-0.05 - lf.hi[2])),
        ([0.0, 0.005], [0.0, 0.02], _touching(-0.05 - palm.hi[2])),
        ([0.0, 0.01], _touching(-0.025 - region.hi[1]), [-0.05 - region.lo[2] + 0.01, 0.0]),
    ]
    P = np.concatenate([np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3) for xs, ys, zs in cases])
    seen = np.zeros(3, int)
    for euler in ([0, 0, 0], [0, 0, 90], [180, 0, 0], [0, 90, 0]):
        rot = Rotation.from_euler("xyz", euler, degrees=True)
        q = xyzw_to_wxyz(rot.as_quat())
        # the same contacts, the hand rotated about the object centre (exactly representable rotations)
        Pr = rot.apply(P)
        r, _ = _assert_same(obj, g, Pr, np.tile(q, (len(Pr), 1)), filt, ref)
        seen += np.bincount(r, minlength=3)
        # every pose a different orientation: tiny random rotations about the identity
        small = Rotation.from_rotvec(np.random.default_rng(euler[0] + euler[2]).normal(scale=1e-4, size=(len(P), 3)))
        qs = xyzw_to_wxyz((rot * small).as_quat())
        _assert_same(obj, g, Pr, qs, filt, ref)
    assert seen.min() > 0, seen
    assert filt.stats["reference"] > 0  # grazing contacts did go to the reference


def test_containment_side_fingers_in_a_block_and_object_inside_the_hand():
    """Parts with no triangle near them: fingers (and palm) poked deep into a block, and an object wholly
    inside the closing region or the palm."""
    g = builtin_gripper("franka_panda")
    block = _obj(trimesh.creation.box(extents=(0.12, 0.12, 0.12)), "block")
    rng = np.random.default_rng(0)
    q = xyzw_to_wxyz(Rotation.from_rotvec(rng.normal(scale=0.05, size=(400, 3))).as_quat())
    # hand below the block's face z = -0.06, fingertips 0 .. 8 cm into it
    P = np.column_stack(
        [rng.uniform(-0.02, 0.02, 400), rng.uniform(-0.02, 0.02, 400), -0.06 - g.fingertip_z + rng.uniform(-0.005, 0.08, 400)]
    )
    r, filt = _assert_same(block, g, P, q)
    assert set(np.unique(r)) == {Outcome.EMPTY, Outcome.COLLISION}
    pebble = _obj(trimesh.creation.box(extents=(0.006, 0.006, 0.006)), "pebble")
    ref = FeasibilityFilter(pebble, g)
    filt = ScatteredFilter(pebble, g, reference=ref)
    small = xyzw_to_wxyz(Rotation.from_rotvec(rng.normal(scale=0.02, size=(50, 3))).as_quat())
    for centre, expect in ((np.array([0.0, 0.0, g.tcp_z]), Outcome.FEASIBLE), (np.asarray(g.palm[0].center), Outcome.COLLISION)):
        R = Rotation.from_quat(small[:, [1, 2, 3, 0]]).as_matrix()
        P = -(R @ centre) + rng.uniform(-0.001, 0.001, (50, 3))  # the pebble at the box's centre
        r, _ = _assert_same(pebble, g, P, small, filt, ref)
        assert np.all(r == expect)


def test_make_filter_scattered_builds_no_grid_machinery():
    obj, g = resolve_object("builtin:box"), builtin_gripper("franka_panda")
    f = make_filter(obj, g, poses="scattered")
    assert isinstance(f, ScatteredFilter) and type(f.inner) is FeasibilityFilter
    assert f.classify(np.zeros((0, 3)), np.zeros((0, 4))).shape == (0,)
    p, q = _sampler_poses(obj, g, 200, seed=7)
    np.testing.assert_array_equal(f.classify(p, q), f.inner.classify(p, q))
    np.testing.assert_array_equal(make_filter(obj, g, "exact", poses="scattered").classify(p, q), f.inner.classify(p, q))


@pytest.mark.slow
@pytest.mark.parametrize("gripper", GRIPPERS)
def test_ycb_sampler_poses_agree_exactly_many(ycb_object, gripper):
    """>= 20,000 sampler poses (every configuration, pseudo-random and Sobol) per gripper on the mug."""
    obj, g = ycb_object("025_mug"), builtin_gripper(gripper)
    ref = FeasibilityFilter(obj, g)
    filt = ScatteredFilter(obj, g, reference=ref)
    total = 0
    for qmc in ("none", "sobol"):
        for i, (name, params) in enumerate(CONFIGURATIONS.values()):
            p, q, _ = make_sampler(name, obj, g, seed=100 + i, params={**params, "qmc": qmc}).candidates(2000)
            _assert_same(obj, g, p, q, filt, ref)
            total += len(p)
    assert total >= 20_000, total
