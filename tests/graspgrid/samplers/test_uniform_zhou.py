"""uniform and zhou: region, distributions, line structure; draw_feasible."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from graspgrid.errors import SpecError
from graspgrid.filtering.exact import Outcome
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.samplers import CONFIGURATIONS, draw_feasible, make_sampler
from graspgrid.samplers.base import quat_from_uniform


def test_random_rotations_are_uniform():
    q = quat_from_uniform(np.random.default_rng(0).random((20000, 3)))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-12)
    z = quat_to_matrix(q)[:, :, 2]  # the approach axis of a uniform rotation is uniform on the sphere
    assert stats.kstest(z[:, 2], "uniform", args=(-1, 2)).pvalue > 1e-3
    assert stats.kstest(np.mod(np.arctan2(z[:, 1], z[:, 0]), 2 * np.pi) / (2 * np.pi), "uniform").pvalue > 1e-3


def test_uniform_positions_within_the_region(box, panda):
    s = make_sampler("uniform", box, panda, seed=0)
    p, _q, drawn = s.candidates(20000)
    assert drawn == 20000 and 0 < len(p) < drawn  # provably-empty candidates are dropped
    assert np.all(p >= s.lo) and np.all(p <= s.hi)
    assert np.allclose(s.hi - s.lo, box.extents + 2 * 0.1195, atol=2e-4)


def test_zhou_points_lie_on_lines_through_the_com(box, panda):
    s = make_sampler("zhou", box, panda, seed=1, params={"spacing": 0.01})
    u = np.random.default_rng(3).random((5, 3))
    for row in u:
        pts = s.line_points(row[None])
        d = pts - s.com
        axis = d[np.argmax(np.linalg.norm(d, axis=1))].copy()
        axis /= np.linalg.norm(axis)
        np.testing.assert_allclose(np.cross(d, axis), 0, atol=1e-12)  # collinear with the centre of mass
        steps = np.diff(d @ axis)
        np.testing.assert_allclose(np.abs(steps), 0.01, atol=1e-12)  # evenly spaced
        assert np.all(pts >= s.lo - 1e-12) and np.all(pts <= s.hi + 1e-12)
        assert len(pts) >= 0.9 * np.linalg.norm(s.hi - s.lo) / 0.01 * 0.4


@pytest.mark.parametrize("config", list(CONFIGURATIONS))
def test_draw_feasible_returns_only_feasible_and_is_reproducible(box, panda, box_filter, config):
    name, params = CONFIGURATIONS[config]
    n = 5 if name in ("uniform", "zhou") else 30
    r1 = draw_feasible(make_sampler(name, box, panda, seed=11, params=params), box_filter, n)
    r2 = draw_feasible(make_sampler(name, box, panda, seed=11, params=params), box_filter, n)
    assert r1.positions.shape == (n, 3) and r1.quats.shape == (n, 4)
    assert np.all(box_filter.classify(r1.positions, r1.quats) == Outcome.FEASIBLE)
    np.testing.assert_array_equal(r1.positions, r2.positions)
    assert r1.attempts >= n and r1.cpu_seconds > 0


def test_max_attempts_raises_a_clear_error(box, panda, box_filter):
    s = make_sampler("uniform", box, panda, seed=0)
    with pytest.raises(SpecError, match="max_attempts=100"):
        draw_feasible(s, box_filter, 1000, max_attempts=100, batch=50)
