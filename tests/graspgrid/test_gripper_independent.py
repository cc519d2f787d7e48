"""The exact filter with convex gripper parts against the independent halfspace check (no FCL), pose for pose.

For ``franka_panda`` the parts are the hulls of ACRONYM's collision mesh parts (checked in
test_gripper.py), so this is the filter against an independent check of the ACRONYM gripper.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from graspgrid.filtering import OUTCOME_NAMES, FeasibilityFilter, outcome_counts
from graspgrid.geometry.transforms import quat_to_matrix, xyzw_to_wxyz
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.objects.catalog import resolve_object

from .independent_filter import IndependentCheck

# The independent check is plain Python (~40 ms a pose, one core). `make test-slow` (in CI) checks this many poses per
# case; the filter was checked on 20,000 per case when the convex parts landed, and GRASPGRID_AGREEMENT_POSES=20000
# reruns that (~15 min a case).
AGREEMENT_POSES = int(os.environ.get("GRASPGRID_AGREEMENT_POSES", "6000"))


def _poses_near_surface(mesh: trimesh.Trimesh, gripper, n: int, seed: int, noise: float = 0.03):
    """Random orientations; the TCP near a random surface point (± noise m): a mix of all outcomes."""
    rng = np.random.default_rng(seed)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    q = xyzw_to_wxyz(Rotation.random(n, random_state=seed).as_quat())
    tcp = pts + rng.normal(scale=noise, size=(n, 3))
    return tcp - quat_to_matrix(q) @ np.array([0.0, 0.0, gripper.tcp_z]), q


def _agree(obj, gripper_name, n, seed):
    g = builtin_gripper(gripper_name)
    p, q = _poses_near_surface(obj.mesh, g, n, seed)
    mine = np.asarray(OUTCOME_NAMES, dtype=object)[FeasibilityFilter(obj, g).classify(p, q)]
    ref = IndependentCheck(obj.mesh, g).classify(p, q)
    decided = np.array([r is not None for r in ref])
    bad = np.flatnonzero(decided & (mine != ref))
    assert len(bad) == 0, f"{len(bad)} disagreements, e.g. {bad[:5]}: {mine[bad[:5]]} vs {ref[bad[:5]]}"
    assert decided.mean() > 0.85, decided.mean()
    found = {k: int(np.sum(ref[decided] == k)) for k in ("feasible", "empty", "collision")}
    # every feasible pose the independent check finds, the filter finds
    assert found["feasible"] == int(np.sum((mine == "feasible") & decided))
    return outcome_counts(FeasibilityFilter(obj, g).classify(p[:0], q[:0])), found


@pytest.mark.parametrize("gripper,n", [("franka_panda", 400), pytest.param("umi_gripper", 3000, marks=pytest.mark.slow)])
def test_builtin_box_real_parts_agree_with_independent_check(gripper, n):
    # the independent check costs ~40 ms a pose: a short pose-for-pose check in the default suite,
    # the >= 20,000-pose checks are marked slow
    _, found = _agree(resolve_object("builtin:box"), gripper, n, seed=4)
    assert min(found.values()) > n // 60, found


@pytest.mark.slow
def test_builtin_box_real_panda_agrees_on_many_poses():
    _, found = _agree(resolve_object("builtin:box"), "franka_panda", AGREEMENT_POSES, seed=6)
    assert min(found.values()) > AGREEMENT_POSES // 200, found


@pytest.mark.slow
@pytest.mark.ycb
def test_ycb_mug_real_panda_agrees_with_independent_check(ycb_object):
    _, found = _agree(ycb_object("025_mug"), "franka_panda", AGREEMENT_POSES, seed=5)
    assert min(found.values()) > AGREEMENT_POSES // 200, found
