"""The Hopf-fibration SO(3) grid: count, norm, uniqueness, resolution, dispersion, speed."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from graspgrid.errors import SpecError
from graspgrid.geometry.so3 import _so3_grid_cached, hopf_to_quat, nominal_resolution, so3_grid, so3_grid_size
from graspgrid.geometry.transforms import quat_to_matrix, xyzw_to_wxyz


def _rotation_angles_to_nearest(grid: np.ndarray, queries: np.ndarray, k: int = 1) -> np.ndarray:
    """Geodesic rotation angle [rad] from each query to its k-th nearest grid rotation (±q identified)."""
    tree = cKDTree(np.concatenate([grid, -grid]))
    d, _ = tree.query(queries, k=k)
    d = d if k == 1 else d[:, -1]
    return 4.0 * np.arcsin(np.clip(d / 2.0, 0.0, 1.0))  # chord on S^3 -> rotation angle


@pytest.mark.parametrize("level", [0, 1, 2, 3])
def test_count_norm_and_no_duplicates_up_to_sign(level):
    q = so3_grid(level)
    assert q.shape == (72 * 8**level, 4) == (so3_grid_size(level), 4)
    assert q.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # each grid point's nearest *other* rotation is well away: no q duplicated as q or -q
    tree = cKDTree(np.concatenate([q, -q]))
    d, idx = tree.query(q, k=2)
    assert np.all(idx[:, 0] == np.arange(len(q)))
    assert d[:, 1].min() > 0.05


@pytest.mark.parametrize("level", [0, 1, 2, 3])
def test_nearest_neighbour_angles_near_nominal_resolution(level):
    q = so3_grid(level)
    nn = _rotation_angles_to_nearest(q, q, k=2)
    nominal = nominal_resolution(level)
    assert math.isclose(math.degrees(nominal), 60.0 / 2**level)
    # The Hopf grid is not perfectly regular: neighbours lie between ~0.8x and 1x the nominal spacing.
    assert nn.max() <= nominal * 1.01
    assert np.median(nn) >= 0.9 * nominal
    assert nn.min() >= 0.75 * nominal


def test_dispersion_roughly_halves_per_level():
    queries = xyzw_to_wxyz(Rotation.random(20000, random_state=7).as_quat())
    disp = [float(_rotation_angles_to_nearest(so3_grid(L), queries).max()) for L in range(4)]
    for L in range(1, 4):
        ratio = disp[L - 1] / disp[L]
        assert 1.6 < ratio < 2.6, (L, disp)
    # dispersion stays below the nominal resolution: every rotation has a grid point within ~7.5 deg at L=3
    assert disp[3] < nominal_resolution(3)


def test_grid_covers_rotations_uniformly():
    """Voronoi cells of equal size: random rotations fall into grid cells about equally often."""
    q = so3_grid(1)
    queries = xyzw_to_wxyz(Rotation.random(200_000, random_state=3).as_quat())
    _, idx = cKDTree(np.concatenate([q, -q])).query(queries)
    counts = np.bincount(idx % len(q), minlength=len(q))
    expected = len(queries) / len(q)
    assert counts.min() > 0.6 * expected and counts.max() < 1.4 * expected


def test_level3_is_fast_and_cached_read_only():
    so3_grid(0)  # import healpy outside the timed part
    _so3_grid_cached.cache_clear()
    t = time.perf_counter()
    q = so3_grid(3)
    assert time.perf_counter() - t < 1.0
    with pytest.raises(ValueError):
        q[0, 0] = 2.0


def test_hopf_coordinates_give_rotations():
    rng = np.random.default_rng(0)
    th, ph, ps = rng.uniform(0, np.pi, 50), rng.uniform(0, 2 * np.pi, 50), rng.uniform(0, 2 * np.pi, 50)
    R = quat_to_matrix(hopf_to_quat(th, ph, ps))
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


@pytest.mark.parametrize("bad", [-1, 8, 2.5, True, "3"])
def test_bad_levels_are_rejected(bad):
    with pytest.raises(SpecError):
        so3_grid(bad)


# Level 0 of the paper's grid, from the formula alone: the 12 HEALPix base pixels at N_side = 1
# in nested order (cos θ, φ in degrees: faces 0-3 north, 4-7 equator, 8-11 south), times
# ψ_k = (k + 1/2) 2π/6, the Hopf tuple read as (x, y, z, w) as Yershova's reference files store it.
LEVEL0_PIXELS = [
    (2 / 3, 45),
    (2 / 3, 135),
    (2 / 3, 225),
    (2 / 3, 315),
    (0.0, 0),
    (0.0, 90),
    (0.0, 180),
    (0.0, 270),
    (-2 / 3, 45),
    (-2 / 3, 135),
    (-2 / 3, 225),
    (-2 / 3, 315),
]


def _paper_level0() -> np.ndarray:
    rows = []
    for cos_theta, phi_deg in LEVEL0_PIXELS:
        theta, phi = math.acos(cos_theta), math.radians(phi_deg)
        for k in range(6):
            psi = (k + 0.5) * 2 * math.pi / 6
            x = math.cos(theta / 2) * math.cos(psi / 2)
            y = math.cos(theta / 2) * math.sin(psi / 2)
            z = math.sin(theta / 2) * math.cos(phi + psi / 2)
            w = math.sin(theta / 2) * math.sin(phi + psi / 2)
            rows.append((w, x, y, z))
    return np.array(rows)


def test_level0_is_the_papers_grid_row_by_row():
    q = so3_grid(0)
    ref = _paper_level0()
    # the same rotation in the same row (q and -q are one rotation)
    assert np.allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)


def test_legacy_convention_is_a_different_set_of_the_same_size():
    new, old = so3_grid(1), so3_grid(1, "legacy")
    assert new.shape == old.shape == (576, 4)
    nearest = np.degrees(2 * np.arccos(np.clip(np.abs(new @ old.T).max(axis=1), 0, 1)))
    assert nearest.max() > 20  # up to 23.9° apart at L = 1
    with pytest.raises(SpecError):
        so3_grid(0, "xyzw")


def test_grid_spec_convention_and_hash_compatibility():
    from graspgrid.geometry.grid import GridSpec

    legacy = GridSpec(step=0.01, so3_level=1, chunk_size=4096, so3_convention="legacy")
    assert "so3_convention" not in legacy.to_dict()  # legacy specs keep their old dict, hence their old hash
    assert GridSpec.from_dict(legacy.to_dict()) == legacy
    new = GridSpec(step=0.01, so3_level=1, chunk_size=4096)
    assert new.so3_convention == "yershova" and new.content_hash() != legacy.content_hash()
    assert GridSpec.from_dict(new.to_dict()) == new
    assert np.array_equal(new.orientations(), so3_grid(1))
