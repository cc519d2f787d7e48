"""Shared pieces of the grasp samplers: random streams (pseudo or quasi), rotations, the feasible-draw loop.

Every sampler draws *candidate* hand poses (positions (n,3) [m] and quaternions (n,4)
w,x,y,z of the ACRONYM hand frame in the object frame: origin at the hand base,
approach +z, fingers along ±x); :func:`draw_feasible` keeps drawing until ``n`` of them
pass the feasibility filters (no collision, object volume between the pads), since a
sample only counts if it passes both (as in the paper).

Randomness: a seeded :class:`numpy.random.Generator`; with ``qmc="sobol"`` or
``"halton"`` the sampler's uniform inputs come from one scrambled low-discrepancy
sequence of its dimension (scipy.stats.qmc), continued across batches, so a quasi-random
sampler is as reproducible as a pseudo-random one (same seed, same poses).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from scipy.stats import qmc

from graspgrid.errors import SpecError

if TYPE_CHECKING:
    from graspgrid.filtering.exact import Classifier

QMC_KINDS = ("none", "sobol", "halton")


class UniformStream:
    """(n, d) uniforms in [0,1): pseudo-random (``kind="none"``) or a scrambled Sobol/Halton sequence."""

    def __init__(self, d: int, rng: np.random.Generator, kind: str = "none"):
        if kind not in QMC_KINDS:
            raise SpecError(f"qmc must be one of {QMC_KINDS}, got {kind!r}")
        self.d, self.rng, self.kind = int(d), rng, kind
        seed = rng.integers(0, 2**63 - 1)
        self._engine = None
        if kind == "sobol":
            self._engine = qmc.Sobol(self.d, scramble=True, seed=np.random.default_rng(seed))
        elif kind == "halton":
            self._engine = qmc.Halton(self.d, scramble=True, seed=np.random.default_rng(seed))

    def draw(self, n: int) -> np.ndarray:
        if self._engine is None:
            return self.rng.random((n, self.d))
        with warnings.catch_warnings():  # Sobol warns when n is not a power of two; the sequence stays valid
            warnings.simplefilter("ignore", UserWarning)
            u = self._engine.random(n)
        return np.minimum(u, np.nextafter(1.0, 0.0))


def quat_from_uniform(u: np.ndarray) -> np.ndarray:
    """Shoemake's map (n,3) uniforms -> (n,4) uniformly distributed unit quaternions w,x,y,z."""
    u1, u2, u3 = u[:, 0], 2 * np.pi * u[:, 1], 2 * np.pi * u[:, 2]
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.stack([b * np.cos(u3), a * np.sin(u2), a * np.cos(u2), b * np.sin(u3)], axis=1)


def orthonormal_perp(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (n,3) completing unit vectors v (n,3) to a right-handed frame (e1, e2, v)."""
    helper = np.where(np.abs(v[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.cross(helper, v)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(v, e1)


def cone_directions(axis: np.ndarray, max_angle: float, u: np.ndarray) -> np.ndarray:
    """Directions (n,3) uniform (in solid angle) within ``max_angle`` [rad] of unit ``axis`` (n,3); u (n,2)."""
    cos_t = 1.0 - u[:, 0] * (1.0 - np.cos(max_angle))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t**2))
    phi = 2 * np.pi * u[:, 1]
    e1, e2 = orthonormal_perp(axis)
    return cos_t[:, None] * axis + sin_t[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)


def frame_from_z(z: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Rotation matrices (n,3,3) with third column z (unit, (n,3)) and the x axis at angle ``roll`` [rad]."""
    e1, e2 = orthonormal_perp(z)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    x = c * e1 + s * e2
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)


def frame_from_xz(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Rotation matrices (n,3,3) from orthonormal x and z axes (n,3)."""
    return np.stack([x, np.cross(z, x), z], axis=2)


def check_angle(name: str, value: float, hi: float) -> float:
    v = float(value)
    if not np.isfinite(v) or not 0.0 <= v <= hi + 1e-12:
        raise SpecError(f"{name} must be an angle in [0, {hi:.6g}] rad, got {value!r}")
    return v


class Sampler(Protocol):
    """What :func:`draw_feasible` needs of a sampler."""

    name: str

    def candidates(self, m: int) -> tuple[np.ndarray, np.ndarray, int]:
        """About m candidate poses: positions (k,3) [m], quats (k,4) w,x,y,z not provably empty, and how many were drawn."""
        ...


@dataclass
class DrawResult:
    """n feasible poses (positions (n,3) [m], quats (n,4) w,x,y,z), and what it took to get them."""

    positions: np.ndarray
    quats: np.ndarray
    attempts: int  # candidate poses drawn (and classified, unless pre-rejected by the grid bound)
    classified: int  # candidate poses given to the filter
    seconds: float  # wall-clock seconds of sampling + filtering
    cpu_seconds: float  # process CPU seconds of sampling + filtering

    def matrices(self) -> np.ndarray:
        from graspgrid.geometry.transforms import poses_to_matrices

        return poses_to_matrices(self.positions, self.quats)


def draw_feasible(
    sampler: Sampler,
    feasibility: Classifier,
    n: int,
    *,
    max_attempts: int | None = None,
    batch: int = 8192,
    progress: Callable[[int], object] | None = None,
) -> DrawResult:
    """Draw candidates from ``sampler`` until ``n`` pass ``feasibility.classify`` (outcome 0).

    ``max_attempts``: give up (:class:`SpecError`, naming the counts) after this many
    candidates; default ``max(100_000, 20_000 * n)``. Samples are kept in draw order, the
    first n feasible ones, so the result depends only on the sampler's seed. ``progress(have)``,
    if given, is called with the feasible samples found so far (at most n) after each batch.
    """
    from graspgrid.filtering.exact import Outcome

    if n < 0:
        raise SpecError(f"n must be >= 0, got {n}")
    limit = int(max_attempts) if max_attempts is not None else max(100_000, 20_000 * int(n))
    t0, c0 = time.perf_counter(), time.process_time()
    pos, qua, have, attempts, classified = [], [], 0, 0, 0
    while have < n:
        if attempts >= limit:
            raise SpecError(
                f"sampler {sampler.name!r} found only {have} of {n} feasible poses in {attempts} attempts "
                f"(max_attempts={limit}); the parameters may leave too few feasible grasps"
            )
        # size the batch to what is still missing at the feasible share seen so far (deterministic,
        # so the result still depends only on the seed), within [256, batch]
        share = have / classified if classified and have else 0.0
        want = (n - have) / share * 1.2 if share > 0 else (2 * n if classified == 0 else batch)
        m = int(min(max(256, want), batch, limit - attempts))
        p, q, drawn = sampler.candidates(m)
        attempts += drawn
        classified += len(p)
        if len(p):
            ok = feasibility.classify(p, q) == Outcome.FEASIBLE
            pos.append(p[ok])
            qua.append(q[ok])
            have += int(ok.sum())
        if progress is not None:
            progress(min(have, n))
    P = np.concatenate(pos)[:n] if pos else np.zeros((0, 3))
    Q = np.concatenate(qua)[:n] if qua else np.zeros((0, 4))
    return DrawResult(P, Q, attempts, classified, time.perf_counter() - t0, time.process_time() - c0)
