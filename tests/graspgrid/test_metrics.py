"""ρ, the exact fast queries (against brute force), and the coverage metrics on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.so3 import so3_grid
from graspgrid.scoring.evaluation import json_safe
from graspgrid.scoring.metrics import (
    OMEGA,
    OMEGA_GRASPGRID_V1,
    OMEGA_PAPER,
    GridCells,
    PoseIndex,
    assignment_coverage,
    cell_coverage,
    cell_keys,
    cov1,
    cov2,
    cov2_from_distances,
    cov3,
    cov3_from_distances,
    coverage_report,
    grid_precision,
    missed_grasps,
    mm_deg,
    nearest_sample_distance,
    omega_value,
    precision,
    rho,
    rho_matrix,
    to_mm_deg,
    within,
)

I = np.array([1.0, 0, 0, 0])


def rotz(deg):
    a = math.radians(deg) / 2
    return np.array([math.cos(a), 0, 0, math.sin(a)])


def rand_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_omega_paper_makes_one_mm_one_degree_of_rotation():
    """The literal reading: 1 mm of pure translation has the ρ of a pure rotation by 1° (half-angle 0.5°)."""
    assert OMEGA == OMEGA_PAPER == pytest.approx(8.7266462599716, rel=1e-12)
    assert rho([0, 0, 0], I, [0.001, 0, 0], I) == pytest.approx(rho([0, 0, 0], I, [0, 0, 0], rotz(1)), abs=1e-15)
    assert rho([0, 0, 0], I, [0.001, 0, 0], I) == pytest.approx(math.radians(0.5), abs=1e-15)
    # the angular term is arccos|<q,q'>| = half the rotation angle: a 20 deg turn counts 10 deg, like 20 mm here
    assert rho([0, 0, 0], I, [0, 0, 0], rotz(20)) == pytest.approx(math.radians(10), abs=1e-12)
    assert rho([0, 0, 0], I, [0.02, 0, 0], I) == pytest.approx(math.radians(10), abs=1e-12)
    # sign of the quaternion does not matter; terms add
    assert rho([0, 0, 0], I, [0, 0.003, 0], -rotz(4)) == pytest.approx(math.radians(3.5), abs=1e-12)
    assert mm_deg(10) == pytest.approx(0.0872665, rel=1e-6) and to_mm_deg(mm_deg(7.5)) == pytest.approx(7.5)


def test_omega_graspgrid_v1_reading_and_parsing():
    assert pytest.approx(17.453292519943, rel=1e-12) == OMEGA_GRASPGRID_V1 == 2 * OMEGA_PAPER
    w = OMEGA_GRASPGRID_V1
    assert rho([0, 0, 0], I, [0.001, 0, 0], I, omega=w) == pytest.approx(math.radians(1), abs=1e-15)
    assert rho([0, 0, 0], I, [0, 0.003, 0], -rotz(4), omega=w) == pytest.approx(math.radians(5), abs=1e-12)
    assert mm_deg(10, w) == pytest.approx(math.radians(10), rel=1e-12)
    assert omega_value("paper") == OMEGA_PAPER and omega_value("GraspGrid-V1") == w
    assert omega_value("20") == 20.0 and omega_value(np.float64(3)) == 3.0
    for bad in ("half", 0, -1.0, float("inf"), True, None, 2e6):
        with pytest.raises(SpecError, match="omega"):
            omega_value(bad)
    with pytest.raises(SpecError, match="omega"):
        PoseIndex(np.zeros((1, 3)), I[None], omega=0.0)


@pytest.mark.parametrize("omega", [OMEGA_PAPER, OMEGA_GRASPGRID_V1, 50.0])
def test_the_index_is_exact_for_its_omega(omega):
    rng = np.random.default_rng(7)
    t1, q1, t2, q2 = _sets(rng, 600, 200, True)
    D = rho_matrix(t2, q2, t1, q1, omega=omega)
    d, _ = PoseIndex(t1, q1, omega=omega, workers=1).nearest(t2, q2)
    np.testing.assert_allclose(d, D.min(axis=1), rtol=0, atol=1e-12)
    eps = np.quantile(D.min(axis=1), [0.2, 0.6]).tolist()
    _check_decisions(PoseIndex(t1, q1, omega=omega, workers=1), t2, q2, D, eps)
    i, jj = PoseIndex(t1, q1, omega=omega).pairs_within(t2, q2, eps[1])
    bi, bj = np.nonzero(eps[1] >= D)
    assert set(zip(i.tolist(), jj.tolist())) == set(zip(bi.tolist(), bj.tolist()))


def _sets(rng, n, m, clustered):
    if clustered:  # many near-duplicates: the hard case for certification
        base_t, base_q = rng.uniform(-0.01, 0.01, (20, 3)), rand_quats(rng, 20)
        k = rng.integers(0, 20, n)
        t1 = base_t[k] + rng.normal(scale=0.002, size=(n, 3))
        q1 = base_q[k] + rng.normal(scale=0.05, size=(n, 4))
    else:
        t1, q1 = rng.uniform(-0.03, 0.03, (n, 3)), rand_quats(rng, n)
    t2, q2 = rng.uniform(-0.03, 0.03, (m, 3)), rand_quats(rng, m)
    return t1, q1 / np.linalg.norm(q1, axis=1, keepdims=True), t2, q2


@pytest.mark.parametrize("seed,clustered", [(0, False), (1, True), (2, False), (3, True)])
def test_nearest_is_exact_against_brute_force(seed, clustered):
    rng = np.random.default_rng(seed)
    t1, q1, t2, q2 = _sets(rng, 1500, 400, clustered)
    D = rho_matrix(t2, q2, t1, q1)
    idx = PoseIndex(t1, q1, workers=1)
    d, j = idx.nearest(t2, q2)
    np.testing.assert_allclose(d, D.min(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(D[np.arange(len(j)), j], d, rtol=0, atol=1e-12)
    cap = 0.25
    dc, jc = idx.nearest(t2, q2, max_distance=cap)
    want = np.where(D.min(axis=1) <= cap, D.min(axis=1), np.inf)
    assert np.array_equal(np.isinf(dc), np.isinf(want)) and np.all(jc[np.isinf(dc)] == -1)
    np.testing.assert_allclose(dc[np.isfinite(dc)], want[np.isfinite(want)], atol=1e-12)
    # threshold mode: every decision rho <= eps agrees with brute force; the distance is an upper bound
    eps = [0.05, 0.1, 0.2]
    dt, jt = idx.nearest(t2, q2, max_distance=max(eps), thresholds=eps)
    for e in eps:
        np.testing.assert_array_equal(within(dt, e), within(D.min(axis=1), e))
    fin = np.isfinite(dt)
    np.testing.assert_allclose(D[np.flatnonzero(fin), jt[fin]], dt[fin], atol=1e-12)
    assert np.all(dt[fin] >= D.min(axis=1)[fin] - 1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_pairs_within_is_exact_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    t1, q1, t2, q2 = _sets(rng, 800, 300, bool(seed))
    eps = 0.35
    i, j = PoseIndex(t1, q1).pairs_within(t2, q2, eps, batch=97)
    bi, bj = np.nonzero(rho_matrix(t2, q2, t1, q1) <= eps)
    assert set(zip(i.tolist(), j.tolist())) == set(zip(bi.tolist(), bj.tolist()))
    assert len(i) == len(bi) > 0


def test_cov1_hand_computed():
    R = np.array([[0, 0, 0], [0.002, 0, 0], [0.010, 0, 0]])
    S = np.array([[0.0, 0, 0]])
    d = nearest_sample_distance(R, np.tile(I, (3, 1)), S, I[None])
    np.testing.assert_allclose(d, [0, mm_deg(2), mm_deg(10)], atol=1e-14)
    assert cov1(d, mm_deg(1)) == pytest.approx(1 / 3)
    np.testing.assert_allclose(cov1(d, [mm_deg(2), mm_deg(9.99), mm_deg(10)]), [2 / 3, 2 / 3, 1.0])  # closed ball
    assert math.isnan(cov1(np.zeros(0), 0.1))
    d1 = nearest_sample_distance(R, np.tile(I, (3, 1)), S, I[None], omega=OMEGA_GRASPGRID_V1)
    np.testing.assert_allclose(d1, np.radians([0, 2, 10]), atol=1e-14)


def test_cov2_cov3_hand_computed():
    """cov2 = exp(-max nearest distance), cov3 = exp(-mean nearest distance), distances in ρ's rad."""
    q = lambda n: np.tile(I, (n, 1))  # noqa: E731
    R = np.array([[0, 0, 0], [0.002, 0, 0], [0.010, 0, 0], [0.010, 0, 0]])  # a duplicate: both count in the mean
    S = np.array([[0.0, 0, 0], [0.0, 0, 0]])  # tied samples
    d = np.array([0, mm_deg(2), mm_deg(10), mm_deg(10)])
    assert cov2(R, q(4), S, q(2)) == pytest.approx(math.exp(-mm_deg(10)), rel=1e-12)
    assert cov3(R, q(4), S, q(2)) == pytest.approx(math.exp(-d.mean()), rel=1e-12)
    w = OMEGA_GRASPGRID_V1  # the other reading: distances twice as large
    assert cov2(R, q(4), S, q(2), omega=w) == pytest.approx(math.exp(-math.radians(10)), rel=1e-12)
    # an outlier of R decides cov2 but moves cov3 by its share only
    R2, S2 = np.vstack([R, [[0.2, 0, 0]]]), S
    assert cov2(R2, q(5), S2, q(2)) == pytest.approx(math.exp(-mm_deg(200)), rel=1e-12)
    assert cov3(R2, q(5), S2, q(2)) == pytest.approx(math.exp(-(d.sum() + mm_deg(200)) / 5), rel=1e-12)
    # X = R: everything covered
    assert cov2(R, q(4), R, q(4)) == 1.0 and cov3(R, q(4), R, q(4)) == 1.0


def test_cov2_cov3_empty_sets():
    q = lambda n: np.tile(I, (n, 1))  # noqa: E731
    R, none_t, none_q = np.zeros((3, 3)), np.zeros((0, 3)), np.zeros((0, 4))
    assert cov2(R, q(3), none_t, none_q) == 0.0 and cov3(R, q(3), none_t, none_q) == 0.0  # empty X
    assert math.isnan(cov2(none_t, none_q, R, q(3))) and math.isnan(cov3(none_t, none_q, R, q(3)))  # empty R
    assert math.isnan(cov2_from_distances(np.zeros(0))) and cov3_from_distances(np.array([np.inf, 0.0])) == 0.0
    out = json_safe(coverage_report(none_t, none_q, R, q(3), [0.1]))
    assert out["cov2"] is None and out["cov3"] is None and out["cov1"]["0.1"] is None
    out = json_safe(coverage_report(R, q(3), none_t, none_q, [0.1]))
    assert out["cov2"] == 0.0 and out["cov3"] == 0.0 and out["cov1"]["0.1"] == 0.0 and out["max_nearest_distance"] is None


@pytest.mark.parametrize("seed,clustered", [(0, False), (1, True), (2, True)])
def test_cov2_cov3_against_brute_force(seed, clustered):
    rng = np.random.default_rng(20 + seed)
    t1, q1, t2, q2 = _sets(rng, 700, 300, clustered)  # X = set 1, R = set 2
    t1[:50], q1[:50] = t1[50:100], -q1[50:100]  # ties: duplicate samples (either sign)
    t2[:20], q2[:20] = t1[:20], q1[:20]  # reference grasps exactly on samples
    for omega in (OMEGA_PAPER, OMEGA_GRASPGRID_V1):
        dmin = rho_matrix(t2, q2, t1, q1, omega=omega).min(axis=1)
        assert cov2(t2, q2, t1, q1, omega=omega) == pytest.approx(math.exp(-dmin.max()), rel=1e-12)
        assert cov3(t2, q2, t1, q1, omega=omega) == pytest.approx(math.exp(-dmin.mean()), rel=1e-12)
        # robust-style subset: cov_i on a subset of R is cov_i of that subset's distances
        sub = rng.random(len(t2)) < 0.3
        assert cov2(t2[sub], q2[sub], t1, q1, omega=omega) == pytest.approx(math.exp(-dmin[sub].max()), rel=1e-12)


def test_assignment_coverage_counts_reference_grasps_that_some_sample_is_closest_to():
    R = np.array([[0, 0, 0], [0.010, 0, 0], [0.050, 0, 0]])
    S = np.array([[0.001, 0, 0], [0.002, 0, 0], [0.041, 0, 0]])
    q = lambda n: np.tile(I, (n, 1))  # noqa: E731
    assert assignment_coverage(R, q(3), S, q(3)) == pytest.approx(2 / 3)  # r0 (twice) and r2
    assert math.isnan(assignment_coverage(np.zeros((0, 3)), np.zeros((0, 4)), S, q(3)))


def test_cell_coverage_and_grid_precision_use_the_grid_cell():
    grid = GridCells(0.005, so3_grid(0))
    g = so3_grid(0)
    R_t = np.array([[0, 0, 0], [0.005, 0, 0], [0.010, 0, 0], [0, 0, 0]])
    R_q = np.stack([g[0], g[0], g[0], g[5]])
    rk = grid.keys(R_t, R_q)
    # samples: one in r0's cell (2 mm off, slightly rotated), one in r3's, one in no reference cell
    S_t = np.array([[0.002, 0.001, -0.002], [0.0, 0.0, 0.0024], [0.030, 0, 0]])
    tilt = g[0] + 0.01 * np.array([0, 1, 0, 0])
    S_q = np.stack([tilt / np.linalg.norm(tilt), g[5], g[0]])
    sk = grid.keys(S_t, S_q)
    assert cell_coverage(rk, sk) == pytest.approx(2 / 4)
    assert grid_precision(rk, sk) == pytest.approx(2 / 3)


def test_cell_keys_are_distinct_for_distinct_cells():
    """Every (orientation, lattice index) of a level-2 and a level-7-sized grid gets its own key."""
    rng = np.random.default_rng(0)
    for n_o, reach in ((4608, 200), (72 * 8**7, 1000)):
        o = np.concatenate([np.arange(min(n_o, 5000)), [n_o - 1, n_o - 1, 1024, 0]])
        ijk = rng.integers(-reach, reach, (len(o), 3))
        ijk[-2:] = ijk[-4:-2]  # orientations 0 and 1024 at the same lattice points as n_o - 1
        keys = cell_keys(o, ijk, n_o)
        rows = {tuple(r) for r in np.column_stack([o, ijk]).tolist()}
        assert len(np.unique(keys)) == len(rows)
    assert cell_keys([1024], [[0, 0, 0]], 4608)[0] != cell_keys([0], [[0, 0, 0]], 4608)[0]
    with pytest.raises(SpecError, match="too far"):
        cell_keys([0], [[1 << 20, 0, 0]], 36864)
    with pytest.raises(SpecError, match="orientation index"):
        cell_keys([4608], [[0, 0, 0]], 4608)


def test_precision_and_missed_grasps():
    assert precision([True, False, True, True]) == 0.75
    assert math.isnan(precision([]))
    np.testing.assert_array_equal(missed_grasps(np.array([0.1, 0.5, np.inf, 0.2]), k=3), [2, 1, 3])


def test_coverage_report_keys_and_errors():
    rng = np.random.default_rng(5)
    t, q = rng.uniform(-0.01, 0.01, (50, 3)), rand_quats(rng, 50)
    out = coverage_report(t, q, t[:10], q[:10], [0.0, 0.1], grid=GridCells(0.005, so3_grid(0)))
    assert out["cov1"]["0"] == pytest.approx(0.2) and out["assignment_coverage"] == pytest.approx(0.2)
    d = rho_matrix(t, q, t[:10], q[:10]).min(axis=1)
    assert out["cov2"] == pytest.approx(math.exp(-d.max())) and out["cov3"] == pytest.approx(math.exp(-d.mean()))
    assert out["max_nearest_distance"] == pytest.approx(d.max()) and out["cell_coverage"] == pytest.approx(0.2)
    assert out["samples"] == 10 and "rad" in out["rho_unit"] and out["omega"] == OMEGA_PAPER
    assert coverage_report(t, q, t[:10], q[:10], [0.1], omega="graspgrid-v1")["omega"] == OMEGA_GRASPGRID_V1
    with pytest.raises(SpecError):
        PoseIndex(t, np.zeros((50, 4)))


def _check_decisions(idx, t2, q2, D, eps, max_distance=None):
    dt, jt = idx.nearest(t2, q2, max_distance=max_distance, thresholds=eps)
    want = D.min(axis=1) if D.shape[1] else np.full(len(D), np.inf)
    if max_distance is not None:
        want = np.where(within(want, max_distance), want, np.inf)
    for e in np.atleast_1d(eps):
        np.testing.assert_array_equal(within(dt, e), within(want, e), err_msg=f"eps={e}")
    fin = np.isfinite(dt)
    assert np.all(jt[~fin] == -1)
    if fin.any():  # the returned pose is that close, and dist bounds the nearest from above
        np.testing.assert_allclose(D[np.flatnonzero(fin), jt[fin]], dt[fin], rtol=0, atol=1e-12)
        assert np.all(dt[fin] >= want[fin] - 1e-12)
    return dt


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_threshold_decisions_many_eps_against_brute_force(seed):
    """Threshold mode (approximate first pass, per-ε certification) decides every ε exactly."""
    rng = np.random.default_rng(10 + seed)
    t1, q1, t2, q2 = _sets(rng, 3000, 600, bool(seed % 2))
    D = rho_matrix(t2, q2, t1, q1)
    idx = PoseIndex(t1, q1, workers=1)
    dmin = D.min(axis=1)
    eps = sorted(set(np.quantile(dmin, [0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99]).tolist()))
    dt = _check_decisions(idx, t2, q2, D, eps[:3])
    assert np.all(np.isfinite(dt))  # uncapped: every query still gets a pose (an upper bound)
    dt = _check_decisions(idx, t2, q2, D, [dmin.min() / 4])  # nothing within 2ε of any query
    assert np.all(np.isfinite(dt)) and np.all(dt >= dmin - 1e-12)
    _check_decisions(idx, t2, q2, D, eps)
    _check_decisions(idx, t2, q2, D, eps[::-1] + eps[:2])  # any order, duplicates
    _check_decisions(idx, t2, q2, D, eps, max_distance=eps[3])  # thresholds beyond the cap
    _check_decisions(idx, t2, q2, D, [eps[0]])
    _check_decisions(idx, t2, q2, D, [mm_deg(5), mm_deg(10), mm_deg(20)], max_distance=mm_deg(20))


def test_threshold_decisions_ties_exactly_at_eps():
    """Samples at exactly ρ = ε (pure translation, pure rotation, and a mix) count as inside."""
    eps = mm_deg(10)
    rng = np.random.default_rng(3)
    n = 200
    t2, q2 = rng.uniform(-0.02, 0.02, (n, 3)), rand_quats(rng, n)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # ρ = ε by translation only (ε/ω metres), by rotation only (arccos|<q,q'>| = ε), and half/half
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)

    def turn(q, half):  # q * (cos h, sin h * axis): arccos|<q, q'>| = h
        r = np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], axis=1)
        w1, v1, w2, v2 = q[:, :1], q[:, 1:], r[:, :1], r[:, 1:]
        return np.concatenate([w1 * w2 - (v1 * v2).sum(1, keepdims=True), w1 * v2 + w2 * v1 + np.cross(v1, v2)], axis=1)

    kind = np.arange(n) % 3
    frac = np.where(kind == 0, 1.0, np.where(kind == 1, 0.0, 0.5))
    t1 = t2 + d * (frac * eps / OMEGA)[:, None]  # OMEGA: the default weight PoseIndex and rho_matrix use
    q1 = turn(q2, (1 - frac) * eps)
    q1 = np.where((rng.random(n) < 0.5)[:, None], q1, -q1)  # either sign
    D = rho_matrix(t2, q2, t1, q1)
    assert np.all(np.abs(np.diag(D) - eps) < 1e-12)
    idx = PoseIndex(t1, q1, workers=1)
    dt = _check_decisions(idx, t2, q2, D, [eps, mm_deg(5)], max_distance=eps)
    assert np.all(within(dt, eps))
    dt = _check_decisions(idx, t2, q2, D, [eps * (1 - 1e-6)])


def test_threshold_decisions_near_the_w0_hemisphere_boundary():
    """Orientations with w ~ 0, where q and -q' are close: both signs must be searched."""
    rng = np.random.default_rng(4)

    def near_w0(n):
        q = rand_quats(rng, n)
        q[:, 0] = rng.normal(scale=0.02, size=n)
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    t1, q1 = rng.uniform(-0.01, 0.01, (2000, 3)), near_w0(2000)
    t2, q2 = rng.uniform(-0.01, 0.01, (500, 3)), near_w0(500)
    q2[::2] *= -1
    D = rho_matrix(t2, q2, t1, q1)
    idx = PoseIndex(t1, q1, workers=1)
    eps = np.quantile(D.min(axis=1), [0.1, 0.5, 0.9]).tolist()
    _check_decisions(idx, t2, q2, D, eps)
    _check_decisions(idx, t2, q2, D, eps, max_distance=eps[1])
    d, _j = idx.nearest(t2, q2)
    np.testing.assert_allclose(d, D.min(axis=1), rtol=0, atol=1e-12)


def test_threshold_decisions_empty_and_degenerate_sets():
    rng = np.random.default_rng(6)
    t, q = rng.uniform(-0.01, 0.01, (20, 3)), rand_quats(rng, 20)
    empty_t, empty_q = np.zeros((0, 3)), np.zeros((0, 4))
    d, j = PoseIndex(empty_t, empty_q).nearest(t, q, max_distance=0.2, thresholds=[0.1, 0.2])
    assert np.all(np.isinf(d)) and np.all(j == -1)
    d, j = PoseIndex(t, q).nearest(empty_t, empty_q, thresholds=[0.1])
    assert d.shape == (0,) and j.shape == (0,)
    # one indexed pose; thresholds=[] behaves like no thresholds (exact nearest)
    idx = PoseIndex(t[:1], q[:1], workers=1)
    D = rho_matrix(t, q, t[:1], q[:1])
    _check_decisions(idx, t, q, D, [0.05, 0.1, 0.3])
    d, _ = idx.nearest(t, q, thresholds=[])
    np.testing.assert_allclose(d, D[:, 0], atol=1e-12)
    # queries identical to indexed poses: distance 0 is inside every ε >= 0
    idx = PoseIndex(t, q, workers=1)
    d = _check_decisions(idx, t, -q, rho_matrix(t, -q, t, q), [0.0, 1e-9])
    assert np.all(within(d, 0.0))
