"""robust_ε over the grid: hand-computed balls and brute force over the full product grid."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.so3 import so3_grid
from graspgrid.scoring.metrics import OMEGA, OMEGA_GRASPGRID_V1, mm_deg, rho, within
from graspgrid.scoring.robustness import GridRobustness, robust_reference

STEP = 0.005


def test_ball_is_face_neighbours_at_one_step():
    q = so3_grid(0)  # 72 orientations, neighbours far more than 5 deg apart
    g = GridRobustness(STEP, q, (np.array([0, 0, 0, 1]), np.array([[0, 0, 0], [1, 0, 0], [0, -1, 0], [1, 0, 0]])))
    eps = mm_deg(5)  # exactly one lattice step: the 6 face neighbours are on the boundary (closed ball)
    assert g.ball_sizes(np.array([0]), eps)[0] == 7
    assert g.ball_sizes(np.array([0]), mm_deg(7.1))[0] == 19  # + 12 edge neighbours at 7.07 mm
    # g = (0, origin): itself and two face neighbours of the same orientation succeed; (1, x+1) is another orientation
    r = g.robustness(np.array([0, 0]), np.array([[0, 0, 0], [3, 0, 0]]), eps)
    np.testing.assert_allclose(r, [3 / 7, 0.0])


def _brute(step, quats, succ_o, succ_ijk, qo, qijk, eps, omega=OMEGA):
    succ = set(zip(succ_o.tolist(), map(tuple, succ_ijk.tolist())))
    m = int(eps / (omega * step)) + 1
    offs = np.array(list(itertools.product(range(-m, m + 1), repeat=3)))
    out = []
    for o, x in zip(qo, qijk):
        num = den = 0
        for o2 in range(len(quats)):
            h = x + offs
            d = rho(x * step, quats[o], h * step, quats[o2], omega=omega)
            inside = within(d, eps)
            den += int(inside.sum())
            num += sum((o2, tuple(v)) in succ for v in h[inside].tolist())
        out.append(num / den)
    return np.array(out)


@pytest.mark.parametrize("seed,omega", [(0, OMEGA), (1, OMEGA_GRASPGRID_V1)])
def test_robustness_matches_brute_force_over_the_product_grid(seed, omega):
    rng = np.random.default_rng(seed)
    quats = so3_grid(1)  # 576 orientations, 30 deg
    n = 3000
    so = rng.integers(0, 40, n)  # successes crowd 40 orientations so that neighbours share them
    sijk = rng.integers(-3, 4, (n, 3))
    g = GridRobustness(STEP, quats, (so, sijk), omega=omega)
    eps = mm_deg(16, omega)
    qo, qijk = so[:25], sijk[:25]
    got = g.robustness(qo, qijk, eps)
    np.testing.assert_allclose(got, _brute(STEP, quats, so, sijk, qo, qijk, eps, omega), rtol=0, atol=1e-12)
    assert got.max() > 0
    keep = g.robust_set(eps, 0.02)
    assert len(g.o) < n  # duplicates in the input count once
    full = g.robustness(g.o, g.ijk, eps)
    np.testing.assert_array_equal(keep, np.flatnonzero(full >= 0.02))
    with pytest.raises(SpecError):
        g.robust_set(eps, 1.5)


def test_robust_reference_is_the_robust_set_with_members_and_omega():
    rng = np.random.default_rng(3)
    quats = so3_grid(1)
    so, sijk = rng.integers(0, 30, 2000), rng.integers(-3, 4, (2000, 3))
    eps = 0.3  # rad: the same ε holds more lattice points under the paper's smaller ω
    pos, q, members, rob = robust_reference(STEP, quats, so, sijk, eps, 0.05)
    g = GridRobustness(STEP, quats, (so, sijk))
    keep = g.robust_set(eps, 0.05)
    np.testing.assert_array_equal(members, g.members[keep])
    np.testing.assert_allclose(pos, sijk[members] * STEP) and np.testing.assert_allclose(q, quats[so[members]])
    assert np.all(rob >= 0.05) and len(members) > 0
    v1 = GridRobustness(STEP, quats, (so, sijk), omega=OMEGA_GRASPGRID_V1)
    assert v1.ball_sizes(np.array([0]), eps)[0] < g.ball_sizes(np.array([0]), eps)[0]
    empty = robust_reference(STEP, quats, np.zeros(0, np.int64), np.zeros((0, 3), np.int64), eps, 0.5)
    assert all(len(a) == 0 for a in empty)
    with pytest.raises(SpecError, match="gamma"):
        robust_reference(STEP, quats, so, sijk, eps, -0.1)
