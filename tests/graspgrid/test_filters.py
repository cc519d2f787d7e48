"""The feasibility filter against an independent dense-point check, and on constructed cases."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from graspgrid.filtering.exact import OUTCOME_NAMES, FeasibilityFilter, Outcome, outcome_counts
from graspgrid.geometry.transforms import quat_to_matrix, xyzw_to_wxyz
from graspgrid.grippers.builtins import franka_panda
from graspgrid.objects.catalog import resolve_object
from graspgrid.objects.mesh import load_object

from .independent_filter import IndependentCheck

G = franka_panda()


def _poses_near_surface(mesh: trimesh.Trimesh, n: int, seed: int, noise: float = 0.03):
    """Random orientations; the TCP placed near a random surface point (± noise m): a mix of all outcomes."""
    rng = np.random.default_rng(seed)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    q = xyzw_to_wxyz(Rotation.random(n, random_state=seed).as_quat())
    R = quat_to_matrix(q)
    tcp = pts + rng.normal(scale=noise, size=(n, 3))
    p = tcp - R @ np.array([0.0, 0.0, G.tcp_z])
    return p, q


def _finger_inside_poses(mesh: trimesh.Trimesh, n: int, seed: int):
    """Poses that put the left finger's centre at a point deep inside the solid."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    cand = rng.uniform(lo, hi, size=(20 * n, 3))
    d = trimesh.proximity.signed_distance(mesh, cand)  # > 0 inside
    deep = cand[d > 0.035][:n]
    q = xyzw_to_wxyz(Rotation.random(len(deep), random_state=seed + 1).as_quat())
    R = quat_to_matrix(q)
    p = deep - R @ np.asarray(G.left_finger.center)
    return p, q


def _compare(obj, p, q, min_decided=0.85):
    fast = FeasibilityFilter(obj, G).classify(p, q)
    ref = IndependentCheck(obj.mesh, G).classify(p, q)
    decided = np.array([r is not None for r in ref])
    names = np.asarray(OUTCOME_NAMES, dtype=object)[fast]
    mismatch = np.flatnonzero(decided & (names != ref))
    assert len(mismatch) == 0, f"{len(mismatch)} disagreements, e.g. pose {mismatch[:5]}: {names[mismatch[:5]]} vs {ref[mismatch[:5]]}"
    assert decided.mean() >= min_decided, f"independent check decided only {decided.mean():.1%}"
    return fast, decided


# The independent check is plain Python (~65 ms a pose): the default suite compares a few hundred poses,
# `make test-slow` thousands.
@pytest.mark.parametrize("n", [400, pytest.param(3000, marks=pytest.mark.slow)])
def test_builtin_box_agrees_with_independent_check(n):
    obj = resolve_object("builtin:box")
    p, q = _poses_near_surface(obj.mesh, n, seed=1)
    fast, _ = _compare(obj, p, q)
    counts = outcome_counts(fast)
    assert min(counts.values()) > n // 60, counts  # every outcome well represented


@pytest.mark.parametrize(
    "name,n",
    [
        ("025_mug", 300),
        ("037_scissors", 300),
        pytest.param("025_mug", 5000, marks=pytest.mark.slow),
        pytest.param("037_scissors", 5000, marks=pytest.mark.slow),
    ],
)
def test_ycb_agrees_with_independent_check(ycb_object, name, n):
    obj = ycb_object(name)
    p, q = _poses_near_surface(obj.mesh, n, seed=2)
    fast, _ = _compare(obj, p, q)
    counts = outcome_counts(fast)
    least = {300: 2, 5000: 40}[n]  # every outcome well represented
    assert counts["feasible"] > least and counts["collision"] > 10 * least and counts["empty"] > least, counts


def test_finger_wholly_inside_a_solid_is_a_collision(ycb_object):
    obj = ycb_object("036_wood_block")  # 10 x 10 x 21 cm: room for a whole finger inside
    p, q = _finger_inside_poses(obj.mesh, 300, seed=3)
    assert len(p) >= 100
    fast, _decided = _compare(obj, p, q, min_decided=0.95)
    assert np.all(fast == Outcome.COLLISION)


def test_whole_gripper_inside_a_big_block_is_a_collision():
    """No triangle touches any part: FCL alone would call this free."""
    block = load_object(trimesh.creation.box(extents=(0.6, 0.6, 0.6)).export(file_type="ply"), file_type="ply")
    q = xyzw_to_wxyz(Rotation.random(50, random_state=0).as_quat())
    out = FeasibilityFilter(block, G).classify(np.zeros((50, 3)), q)
    assert np.all(out == Outcome.COLLISION)


def test_small_object_inside_the_palm_box_is_a_collision():
    """An object wholly inside a part box: no triangle crosses the box surface either."""
    pebble = load_object(trimesh.creation.box(extents=(0.006, 0.006, 0.006)).export(file_type="ply"), file_type="ply")
    # palm box centre at hand-frame (0.0018, 0, 0.02): put the hand so that the pebble sits there
    p = -np.asarray(G.palm[0].center)[None]
    out = FeasibilityFilter(pebble, G).classify(p, np.array([[1.0, 0, 0, 0]]))
    assert out.tolist() == [Outcome.COLLISION]


def test_object_inside_the_closing_region_is_feasible():
    pebble = load_object(trimesh.creation.box(extents=(0.006, 0.006, 0.006)).export(file_type="ply"), file_type="ply")
    p = -np.array([[0.0, 0.0, G.tcp_z]])  # pebble at the TCP, between the pads, touching nothing
    out = FeasibilityFilter(pebble, G).classify(p, np.array([[1.0, 0, 0, 0]]))
    assert out.tolist() == [Outcome.FEASIBLE]


def test_constructed_box_grasps():
    """Across the 5 cm side: feasible. Across the 10 cm side: the fingers hit it. Far away: empty."""
    obj = resolve_object("builtin:box")  # 5 x 5 x 10 cm, centred
    f = FeasibilityFilter(obj, G)
    top = np.array([[0.0, 0.0, 0.05 + G.fingertip_z - 0.02]])  # approach -z from above, 2 cm deep
    down = xyzw_to_wxyz(Rotation.from_euler("x", 180, degrees=True).as_quat())[None]
    assert f.classify(top, down).tolist() == [Outcome.FEASIBLE]
    # approach along -x at the box centre, fingers along z (the 10 cm side): collision
    R = Rotation.from_matrix(np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]]).T)
    q_side = xyzw_to_wxyz(R.as_quat())[None]
    p_side = -(R.as_matrix() @ np.array([0, 0, G.tcp_z]))[None]
    assert f.classify(p_side, q_side).tolist() == [Outcome.COLLISION]
    assert f.classify(top + [0.5, 0, 0], down).tolist() == [Outcome.EMPTY]


def test_grazing_contact_counts_as_collision():
    """A pad exactly on the box's face: touching is a collision (closed sets); 0.5 mm away it is a grasp."""
    obj = resolve_object("builtin:box")
    f = FeasibilityFilter(obj, G)
    # fingers along x straddle the 5 cm side; shift the hand +x until the right pad (x = -0.0399) meets x = -0.025
    x = G.right_finger.hi[0] * -1 - 0.025
    z = -0.05 - G.palm[0].hi[2] - 0.004  # palm 4 mm below the box's bottom face, pads around its lower end
    p = np.array([[x, 0.0, z]])
    ident = np.array([[1.0, 0, 0, 0]])
    assert f.classify(p, ident).tolist() == [Outcome.COLLISION]
    assert f.classify(p - [0.0005, 0, 0], ident).tolist() == [Outcome.FEASIBLE]


def test_matrix_form_and_empty_input():
    obj = resolve_object("builtin:box")
    f = FeasibilityFilter(obj, G)
    p, q = _poses_near_surface(obj.mesh, 200, seed=9)
    T = np.tile(np.eye(4), (200, 1, 1))
    T[:, :3, :3] = quat_to_matrix(q)
    T[:, :3, 3] = p
    np.testing.assert_array_equal(f.classify_matrices(T), f.classify(p, q))
    assert f.classify(np.zeros((0, 3)), np.zeros((0, 4))).shape == (0,)
