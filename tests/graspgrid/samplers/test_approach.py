"""approach surface(α, β): geometry of the sampled frames, cones, roll distribution."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from graspgrid.errors import SpecError
from graspgrid.geometry.transforms import quat_to_matrix
from graspgrid.samplers import make_sampler
from graspgrid.samplers.base import orthonormal_perp

from .conftest import box_distance_to_surface


def _angle(u, v):
    return np.arccos(np.clip((u * v).sum(axis=1), -1, 1))


def test_approach_00_is_exactly_along_the_inward_normal(box, panda):
    s = make_sampler("approach", box, panda, seed=1, params={"alpha": 0, "beta": 0})
    f = s.sample_frames(2000)
    assert box_distance_to_surface(f["p"]).max() < 1e-8  # the box mesh is float32-exact
    np.testing.assert_array_equal(f["a"], -f["n"])  # exactly, no rounding through a cone
    p, q, _ = make_sampler("approach", box, panda, seed=1, params={"alpha": 0, "beta": 0}).candidates(2000)
    R = quat_to_matrix(q)  # same seed: the same samples, through the output quaternions
    # the output pose's approach axis is the inward normal, and the finger base sits s along the normal
    np.testing.assert_allclose(R[:, :, 2], -f["n"], atol=1e-12)
    base = p + s.z_base * R[:, :, 2]
    np.testing.assert_allclose(base, f["p"] + f["s"][:, None] * f["n"], atol=1e-12)
    assert f["s"].min() >= 0 and f["s"].max() <= s.finger_length
    assert s.finger_length == pytest.approx(panda.fingertip_z - panda.left_finger.lo[2])  # base of the finger part


@pytest.mark.parametrize("alpha,beta", [(0.0, np.pi), (np.pi / 2, 0.0), (0.4, 0.3)])
def test_directions_stay_in_their_cones(box, panda, alpha, beta):
    f = make_sampler("approach", box, panda, seed=2, params={"alpha": alpha, "beta": beta}).sample_frames(4000)
    assert _angle(f["d"], f["n"]).max() <= alpha + 1e-7  # arccos near 1 is good to ~1e-8
    assert _angle(f["a"], -f["d"]).max() <= beta + 1e-7
    if beta == np.pi:  # uniform approach over the sphere: cos of the angle to -d is uniform in [-1, 1]
        assert stats.kstest((f["a"] * -f["d"]).sum(1), "uniform", args=(-1, 2)).pvalue > 1e-3
    if alpha > 0:  # uniform in the cone's solid angle
        c = (f["d"] * f["n"]).sum(1)
        lo = np.cos(alpha)
        assert stats.kstest(c, "uniform", args=(lo, 1 - lo)).pvalue > 1e-3


def test_roll_is_uniform(box, panda):
    s = make_sampler("approach", box, panda, seed=3, params={"alpha": 0.2, "beta": 0.2})
    f = s.sample_frames(5000)
    R = f["R"]  # recompute the roll from the frames actually built
    e1, e2 = orthonormal_perp(f["a"])
    roll = np.mod(np.arctan2((R[:, :, 0] * e2).sum(1), (R[:, :, 0] * e1).sum(1)), 2 * np.pi)
    assert stats.kstest(roll / (2 * np.pi), "uniform").pvalue > 1e-3
    counts = np.histogram(roll, bins=12, range=(0, 2 * np.pi))[0]
    assert stats.chisquare(counts).pvalue > 1e-3


def test_reproducible_and_qmc(box, panda):
    a = make_sampler("approach", box, panda, seed=7, params={"alpha": "pi/6", "beta": 0}).candidates(64)
    b = make_sampler("approach", box, panda, seed=7, params={"alpha": "pi/6", "beta": 0}).candidates(64)
    np.testing.assert_array_equal(a[0], b[0])
    c = make_sampler("approach", box, panda, seed=7, params={"alpha": 0.5, "qmc": "sobol"}).candidates(64)
    d = make_sampler("approach", box, panda, seed=7, params={"alpha": 0.5, "qmc": "sobol"}).candidates(64)
    np.testing.assert_array_equal(c[0], d[0])
    assert not np.allclose(a[0], c[0])


def test_bad_parameters(box, panda):
    with pytest.raises(SpecError, match="alpha"):
        make_sampler("approach", box, panda, params={"alpha": 4.0})
    with pytest.raises(SpecError, match="no parameter"):
        make_sampler("approach", box, panda, params={"s_min": -0.01})
    with pytest.raises(SpecError, match="qmc"):
        make_sampler("approach", box, panda, params={"qmc": "lattice"})
    with pytest.raises(SpecError, match="unknown sampler"):
        make_sampler("gpd", box, panda)
