"""The collision certificates for sampler poses change no outcome of the reference filter."""

from __future__ import annotations

import numpy as np

from graspgrid.filtering.exact import FeasibilityFilter
from graspgrid.filtering.prefilter import DELTA, CertifiedFilter, inscribed_balls
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.samplers import CONFIGURATIONS, make_sampler


def test_inscribed_balls_lie_in_the_shrunk_box(panda):
    for part in panda.collision_parts:
        c, r = inscribed_balls(part.lo, part.hi)
        assert np.all(c - r >= part.lo + DELTA - 1e-15) and np.all(c + r <= part.hi - DELTA + 1e-15)


def _check(obj, panda, n):
    ref = FeasibilityFilter(obj, panda)
    cert = CertifiedFilter(ref, obj, panda)
    for i, (name, params) in enumerate(CONFIGURATIONS.values()):
        p, q, _ = make_sampler(name, obj, panda, seed=i, params=params).candidates(n)
        np.testing.assert_array_equal(cert.classify(p, q), ref.classify(p, q))
    assert cert.certified > 0


def test_same_outcomes_as_the_reference_on_the_box(box, panda):
    _check(box, panda, 1500)


def test_same_outcomes_as_the_reference_on_the_mug(ycb_object, panda):
    _check(ycb_object("025_mug"), panda, 1500)


def _hits_by_tree(cert, p, q):
    """The certificate with KD-tree queries only (no distance grid): a sample within r of some ball centre."""
    R = quat_to_matrix(q)
    hit = np.zeros(len(p), bool)
    for c, rad in zip(cert._centres, cert._radii):
        d, _ = cert._tree.query(p + R @ c, k=1, distance_upper_bound=rad)
        hit |= np.isfinite(d)
    return hit


def test_distance_grid_decides_exactly_what_the_kd_tree_decides(box, panda):
    """The grid shortcut certifies exactly the poses the KD-tree-only test certifies (hits and misses)."""
    cert = CertifiedFilter(FeasibilityFilter(box, panda), box, panda)
    rng = np.random.default_rng(5)
    for i, (name, params) in enumerate(CONFIGURATIONS.values()):
        p, q, _ = make_sampler(name, box, panda, seed=10 + i, params=params).candidates(2000)
        # also poses nudged by fractions of the grid spacing, to land near the grid's decision boundaries
        p = np.concatenate([p, p + rng.uniform(-1e-3, 1e-3, p.shape)])
        q = np.concatenate([q, q])
        R = quat_to_matrix(q)
        fast = cert._hits(p, R)
        np.testing.assert_array_equal(fast, _hits_by_tree(cert, p, q))
        assert 0 < fast.sum() < len(fast) or name == "uniform"
