"""Incremental SO(3) grid from the Hopf fibration (Yershova, Jain, LaValle, Mitchell 2010).

SO(3) is S^3 with antipodes identified, and S^3 fibres over S^2 with S^1 fibres (the
Hopf fibration). Yershova et al. build a uniform, incremental grid by taking a
HEALPix grid on the base S^2 (12 * 4^L cells, nested ordering) and 6 * 2^L evenly
spaced points on each fibre, and mapping each pair through the Hopf coordinates

    q = (cos(θ/2) cos(ψ/2), cos(θ/2) sin(ψ/2), sin(θ/2) cos(φ + ψ/2), sin(θ/2) sin(φ + ψ/2)),

θ, φ the HEALPix cell centre (colatitude, longitude) and ψ in [0, 2π) the fibre
angle. Level L has 72 * 8^L rotations with a nominal resolution of 60° / 2^L
(L = 3: 36,864 rotations at 7.5°). The grid is ordered S^2 cell-major (nested
HEALPix order), fibre-minor, so index ``i`` is (cell ``i // n_psi``, fibre point
``i % n_psi``).

Component order. Yershova's reference implementation — whose files
(``so3_{72,576,4608,36864}``, shipped by graspsampling-py) are the paper's grids — stores
the tuple above as **(x, y, z, w)**, scalar last. :data:`YERSHOVA` (the default) reads it
that way, so orientation ``o`` names the same rotation as row ``o`` of those files at every
level. :data:`LEGACY` reads the same tuple as (w, x, y, z): a grid of the same size and
dispersion but a different set of rotations (only 22 % of level 0 coincide), kept so that
results computed on it stay reproducible. Either way quaternions are returned
(w, x, y, z), sign normalised to w >= 0.

The fibre points sit at cell centres ``(k + 1/2) 2π / n_psi``, as in the reference
implementation, so no grid point is the identity.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.geometry.transforms import canonical_quat

YERSHOVA = "yershova"  # the reference implementation's (x, y, z, w) reading: the paper's grids
LEGACY = "legacy"  # the Hopf tuple read as (w, x, y, z)
CONVENTIONS = (YERSHOVA, LEGACY)
MAX_LEVEL = 7  # 72 * 8^7 = 150,994,944 rotations (0.47°); beyond this the grid alone is > 4 GB.


def so3_grid_size(level: int) -> int:
    """Number of rotations at level L: 72 * 8^L."""
    _check_level(level)
    return 72 * 8**level


def nominal_resolution(level: int) -> float:
    """Nominal angular resolution [rad] of level L: 60° / 2^L."""
    _check_level(level)
    return math.radians(60.0) / 2**level


def _check_level(level: int) -> None:
    if not isinstance(level, (int, np.integer)) or isinstance(level, bool):
        raise SpecError(f"SO(3) grid level must be an integer, got {level!r}")
    if not 0 <= level <= MAX_LEVEL:
        raise SpecError(f"SO(3) grid level must be in [0, {MAX_LEVEL}], got {level}")


def hopf_tuple(theta: np.ndarray, phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Hopf coordinates (θ in [0, π], φ in [0, 2π), ψ in [0, 2π)) -> the (N,4) Hopf tuple
    (cos(θ/2) cos(ψ/2), cos(θ/2) sin(ψ/2), sin(θ/2) cos(φ + ψ/2), sin(θ/2) sin(φ + ψ/2))."""
    ct, st = np.cos(theta / 2), np.sin(theta / 2)
    return np.stack(
        [ct * np.cos(psi / 2), ct * np.sin(psi / 2), st * np.cos(phi + psi / 2), st * np.sin(phi + psi / 2)],
        axis=-1,
    )


def hopf_to_quat(theta: np.ndarray, phi: np.ndarray, psi: np.ndarray, convention: str = YERSHOVA) -> np.ndarray:
    """Hopf coordinates -> (N,4) quaternions (w,x,y,z) under ``convention`` (see the module docstring)."""
    t = hopf_tuple(theta, phi, psi)
    if convention == YERSHOVA:
        return t[..., [3, 0, 1, 2]]  # the tuple is (x, y, z, w)
    if convention == LEGACY:
        return t
    raise SpecError(f"SO(3) grid convention must be one of {CONVENTIONS}, got {convention!r}")


@functools.lru_cache(maxsize=4)
def _so3_grid_cached(level: int, convention: str) -> np.ndarray:
    import healpy  # imported lazily: it pulls in astropy (~0.8 s)

    nside = 2**level
    theta, phi = healpy.pix2ang(nside, np.arange(12 * nside * nside), nest=True)
    n_psi = 6 * 2**level
    psi = (np.arange(n_psi) + 0.5) * (2 * np.pi / n_psi)
    q = hopf_to_quat(np.repeat(theta, n_psi), np.repeat(phi, n_psi), np.tile(psi, len(theta)), convention)
    q = canonical_quat(q)
    q.setflags(write=False)
    return q


def so3_grid(level: int, convention: str = YERSHOVA) -> np.ndarray:
    """The level-L Hopf grid as a read-only (72 * 8^L, 4) float64 array of unit quaternions (w,x,y,z).

    convention : :data:`YERSHOVA` (default; row o is the paper's orientation o) or :data:`LEGACY`.
    """
    _check_level(level)
    if convention not in CONVENTIONS:
        raise SpecError(f"SO(3) grid convention must be one of {CONVENTIONS}, got {convention!r}")
    return _so3_grid_cached(int(level), convention)
