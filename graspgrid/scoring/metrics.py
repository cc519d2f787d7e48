"""The paper's grasp-set metrics (Eppner, Mousavian, Fox 2019, Sec. 4), with exact fast ρ queries.

Distance
--------
    ρ(g, h) = ω ‖g_t − h_t‖ + arccos |⟨g_q, h_q⟩|     [rad, "rad-equivalent"]

The paper picks ω "such that a pure translation of 1 mm equals a pure rotation of 1°".
The angular term arccos|⟨q, q'⟩| is *half* the geodesic rotation angle, so a pure
rotation by 1° makes it 0.5° = π/360 rad; read literally, ω = (π/360 rad) / 1 mm =
8.72665 rad/m (:data:`OMEGA_PAPER`, the default everywhere). A second reading, "1 mm
equals 1° of the arccos term", gives ω = (π/180 rad) / 1 mm = 17.4533 rad/m
(:data:`OMEGA_GRASPGRID_V1`); it is what evaluations stored before ω became a
parameter mean, and they keep that meaning. Every function here takes ``omega``
[rad/m]; :func:`omega_value` turns the names ``paper`` / ``graspgrid-v1`` or a number
into it. The angular term is the paper's, kept exactly.

"mm-deg": :func:`mm_deg` ``(x, omega)`` is the ρ [rad] of a pure translation of x mm,
ω·x·1e-3. Under the paper's ω that is also the ρ of a pure rotation by x°; under
graspgrid-v1 it is the ρ of a rotation by 2x° (x° of the arccos term).

Exactness of the fast queries
-----------------------------
ρ is not a norm of one Euclidean embedding, so queries are *bounded then certified*.
Embed a pose as x(g) = (ω g_t, g_q) ∈ R^7 (so an index is built for one ω) and store
both signs ±q of every indexed pose. With a = ω‖Δt‖ and chord c = min(|p − q|, |p + q|)
of unit quaternions, |⟨p, q⟩| = 1 − c²/2, so arccos|⟨p, q⟩| = 2 arcsin(c/2) ≥ c, hence

    ρ ≥ a + c ≥ sqrt(a² + c²) = d_E   (the Euclidean distance to the nearer sign copy).

So every pose with ρ ≤ r has d_E ≤ r: a Euclidean (cKDTree) ball of radius r is a
superset of the ρ-ball, and after k Euclidean nearest neighbours with k-th distance
d_k, no unseen pose can have ρ < d_k. Candidates are then scored with the exact ρ;
a nearest neighbour is accepted only when its exact ρ ≤ d_k (else k grows, and
finally a Euclidean ball of radius "best ρ so far" is scanned). Results are exact up to
floating-point rounding of ρ itself (ties at ≤ 1e-12 rad). Tested against brute force.

Threshold decisions (cov1) only need, per query and ε, *a witness* (a pose with exact
ρ ≤ ε) or *a proof* (a lower bound > ε on ρ of every pose not yet scored). They start
from one (1+a)-approximate Euclidean nearest neighbour (scipy guarantees the returned
distance d ≤ (1+a)·d*, so d* ≥ d/(1+a) is a proven bound, at a fraction of the exact
search's cost), then certify each ε still open with exact k-NN / ball searches of radius
ε·(1+1e-9) only — never a wider ball. Every bound is shrunk by (1 − 1e-12) against
rounding and compared with the :func:`within` tie value, so decisions stay exact.

Metrics (R = successful reference grasps, X = samples; all poses hand-in-object)
------------------------------------------------------------------------------
With d(g) = min_{x∈X} ρ(x, g) the exact nearest-sample distance of g ∈ R:

* ``cov1_ε(X, R)`` = |{g ∈ R : d(g) ≤ ε}| / |R| (closed ball; ε in rad; ties within
  1e-12 relative count as inside, see :func:`within`).
* ``cov2(X, R)`` = exp(−max_{g∈R} d(g)) — dispersion-based; one outlier of R decides it.
* ``cov3(X, R)`` = exp(−(1/|R|) Σ_{g∈R} d(g)) — from the mean shortest distance.
* Robust versions cov_i^{ε,γ}(X, R) = cov_i(X, robust_{ε,γ}(R)) (:mod:`graspgrid.scoring.robustness`).
* Empty sets: empty R gives NaN for every coverage (``null`` in JSON output); empty X
  and non-empty R gives d = ∞, so cov1 = cov2 = cov3 = 0.
* ``precision``: share of samples that succeeded (their simulation labels); without
  labels, ``grid_precision`` estimates it as the share of samples whose grid cell is a
  successful grid grasp.

Two further ε-free coverages of a dense *grid* reference (this project's, not the paper's):

* ``cell_coverage``: the share of R whose cell of the dense grid — its ρ-Voronoi cell
  among all grid poses, lattice × SO(3) grid — contains a sample. The nearest grid pose
  under ρ factorises (ρ is a sum of a position and an orientation term over a product
  set, for every ω > 0): the nearest lattice point (rounding) and the nearest grid
  orientation (max |⟨q, q_o⟩|). Needs the reference's grid spec.
* ``assignment_coverage``: the share of R that is the ρ-nearest member of R of at least
  one sample (each sample votes for its closest successful grasp, wherever it lies).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from graspgrid.errors import SpecError

OMEGA_PAPER = (math.pi / 360.0) / 1e-3  # 8.72665 rad/m: 1 mm of translation == a pure rotation by 1 degree
OMEGA_GRASPGRID_V1 = (math.pi / 180.0) / 1e-3  # 17.4533 rad/m: 1 mm == 1 degree of arccos|<q,q'>| (2 deg of rotation)
OMEGA = OMEGA_PAPER  # the default of every function taking omega
OMEGA_READINGS = {"paper": OMEGA_PAPER, "graspgrid-v1": OMEGA_GRASPGRID_V1}
MAX_OMEGA = 1e6  # rad/m; a larger weight makes the rotation term meaningless at float precision
_K = 8  # Euclidean candidates per nearest-neighbour query before certification
_APPROX_EPS = 1.0  # first pass of threshold decisions: (1+eps)-approximate nearest neighbour
_K_STAGE = 16  # exact neighbours per query when certifying one threshold (before a full ball)


def omega_value(value) -> float:
    """ω [rad/m] from a reading's name (``paper``, ``graspgrid-v1``) or a number [rad/m] in (0, 1e6]; SpecError else."""
    if isinstance(value, str):
        name = value.strip().lower()
        if name in OMEGA_READINGS:
            return OMEGA_READINGS[name]
        try:
            value = float(name)
        except ValueError:
            raise SpecError(f"omega must be {' or '.join(OMEGA_READINGS)} or a number [rad/m], got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SpecError(f"omega must be a number [rad/m] or a reading's name, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and 0.0 < v <= MAX_OMEGA):
        raise SpecError(f"omega must be in (0, {MAX_OMEGA:g}] rad/m, got {value!r}")
    return v


def omega_name(omega: float) -> str | None:
    """The reading's name of ``omega`` (``paper`` / ``graspgrid-v1``), or None for another value."""
    return next((k for k, v in OMEGA_READINGS.items() if v == float(omega)), None)


def rho_unit(omega: float = OMEGA) -> str:
    """A one-line statement of ρ's unit and weight, for JSON outputs."""
    name = omega_name(omega)
    return (
        f"rad (rad-equivalent: omega*|dt| + arccos|<q,q'>|, omega = {float(omega):.6g} rad/m"
        f"{f' ({name})' if name else ''}; 1 mm == {mm_deg(1.0, omega):.6g} rad)"
    )


def mm_deg(x: float, omega: float = OMEGA) -> float:
    """ρ [rad] of a pure translation of ``x`` mm: ω·x·1e-3 (under the paper's ω also a pure rotation by x°)."""
    return float(omega) * float(x) * 1e-3


def to_mm_deg(rho_value, omega: float = OMEGA):
    """ρ [rad] -> the mm of pure translation with that ρ (inverse of :func:`mm_deg`)."""
    return np.asarray(rho_value, np.float64) / (float(omega) * 1e-3)


# A radius as text: a number, then optionally a unit ("rad"; "mm", "deg" and "mm-deg" all mean mm-deg).
_EPS_UNITS = {"": None, "rad": None, "mm": "mm-deg", "deg": "mm-deg", "mm-deg": "mm-deg", "mmdeg": "mm-deg"}


def parse_eps(value, omega: float | None = None) -> float:
    """ε [rad] of ρ from a number [rad] or a text: ``'0.17'``, ``'0.17 rad'``, ``'20mm'``, ``'20 mm-deg'``, ``'20deg'``.

    The CLI's ``--eps`` and the REST ``eps`` fields both read radii with this, so the two agree.
    ``mm``, ``deg`` and ``mm-deg`` are :func:`mm_deg` units: the ρ of a pure translation of that
    many mm under ``omega`` [rad/m] (default the paper's, where it is also a pure rotation by that
    many degrees). Raises SpecError for an unknown unit, a non-number, a negative or a non-finite value.
    """
    w = OMEGA if omega is None else float(omega)
    if isinstance(value, bool):
        raise SpecError(f"not an ε (a number [rad], or a text like '20mm' / '20 mm-deg' / '0.17 rad'): {value!r}")
    if isinstance(value, (int, float, np.integer, np.floating)):
        v = float(value)
    elif isinstance(value, str) and len(value) <= 64:
        t = value.strip().lower()
        number = t.rstrip("abcdefghijklmnopqrstuvwxyz- ")
        unit = t[len(number) :].strip()
        if unit not in _EPS_UNITS:
            raise SpecError(f"unknown ε unit {unit!r} in {value!r}: write rad (or no unit), mm, deg or mm-deg")
        try:
            x = float(number)
        except ValueError:
            raise SpecError(f"not an ε (a number [rad], or a text like '20mm' / '20 mm-deg' / '0.17 rad'): {value!r}") from None
        v = mm_deg(x, w) if _EPS_UNITS[unit] else x
    else:
        raise SpecError(f"not an ε (a number [rad], or a text like '20mm' / '20 mm-deg' / '0.17 rad'): {value!r}")
    if not (math.isfinite(v) and v >= 0):
        raise SpecError(f"ε must be a finite number >= 0, got {value!r}")
    return v


RHO_UNIT = rho_unit(OMEGA)


def _unit(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, np.float64).reshape(-1, 4)
    n = np.sqrt((q * q).sum(axis=1, keepdims=True))
    if np.any(~np.isfinite(n)) or np.any(n < 1e-9):
        raise SpecError("quaternions must be finite and non-zero")
    return q / n


def half_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """arccos|⟨q1, q2⟩| [rad] row-wise, (..., 4) unit quaternions; in [0, π/2].

    Evaluated as 2·atan2(|q1 − s q2|, |q1 + s q2|), s = sign⟨q1, q2⟩ (the same angle,
    but accurate near 0 where arccos loses half the digits: identical rotations give 0).
    """
    q1, q2 = np.asarray(q1, np.float64), np.asarray(q2, np.float64)
    d = q1[..., 0] * q2[..., 0] + q1[..., 1] * q2[..., 1] + q1[..., 2] * q2[..., 2] + q1[..., 3] * q2[..., 3]
    s = np.where(d < 0, -1.0, 1.0)[..., None]
    a = q1 - s * q2
    b = q1 + s * q2
    return 2.0 * np.arctan2(np.sqrt((a * a).sum(axis=-1)), np.sqrt((b * b).sum(axis=-1)))


def within(d, eps):
    """ρ-ball membership d ≤ ε, closed, with ties up to 1e-12 relative (+1e-15 rad) counted as inside."""
    return np.asarray(d) <= _tie(eps)


def _tie(eps):
    return np.asarray(eps, np.float64) * (1 + 1e-12) + 1e-15


def rho(t1: np.ndarray, q1: np.ndarray, t2: np.ndarray, q2: np.ndarray, *, omega: float = OMEGA) -> np.ndarray:
    """ρ [rad] between poses (t [m] (...,3), unit q w,x,y,z (...,4)), broadcasting; omega [rad/m]."""
    dt = np.asarray(t1, np.float64) - np.asarray(t2, np.float64)
    return float(omega) * np.sqrt((dt * dt).sum(axis=-1)) + half_angle(q1, q2)


def rho_matrix(t1, q1, t2, q2, *, omega: float = OMEGA) -> np.ndarray:
    """Brute-force (N, M) matrix of ρ [rad]; for tests and small sets."""
    t1, t2 = np.asarray(t1, np.float64), np.asarray(t2, np.float64)
    return rho(t1[:, None, :], _unit(q1)[:, None, :], t2[None, :, :], _unit(q2)[None, :, :], omega=omega)


def _embed(t: np.ndarray, q: np.ndarray, omega: float) -> np.ndarray:
    return np.concatenate([float(omega) * np.asarray(t, np.float64).reshape(-1, 3), q], axis=1)


class PoseIndex:
    """Exact nearest-neighbour and radius queries under ρ over a fixed pose set.

    positions (N,3) [m], quats (N,4) w,x,y,z (normalised here). ``omega`` [rad/m]: ρ's
    weight; the R^7 embedding scales translations by it, so an index answers for that ω
    only. ``workers``: threads of the cKDTree queries (-1 = all cores). Distances
    returned are ρ [rad].
    """

    def __init__(self, positions: np.ndarray, quats: np.ndarray, *, omega: float = OMEGA, workers: int = -1, leafsize: int = 32):
        self.t = np.ascontiguousarray(np.asarray(positions, np.float64).reshape(-1, 3))
        self.q = _unit(quats)
        if len(self.t) != len(self.q):
            raise SpecError(f"{len(self.t)} positions but {len(self.q)} quaternions")
        self.n = len(self.t)
        self.workers = workers
        self.omega = omega_value(omega)
        x = _embed(self.t, self.q, self.omega)
        x2 = np.concatenate([x, x], axis=0)
        x2[self.n :, 3:] *= -1.0  # the -q copy of every pose
        # None for an empty index; the query methods run only when n > 0
        self.tree: Any = cKDTree(x2, leafsize=leafsize, balanced_tree=False, compact_nodes=False) if self.n else None

    def __len__(self) -> int:
        return self.n

    def _exact(self, t, q, j):
        return self.omega * np.sqrt(((self.t[j] - t[:, None, :]) ** 2).sum(-1)) + half_angle(self.q[j], q[:, None, :])

    def nearest(self, positions, quats, *, max_distance: float | None = None, thresholds=None) -> tuple[np.ndarray, np.ndarray]:
        """Exact ρ-nearest indexed pose of each query.

        Returns (dist (M,) float64 [rad], index (M,) int64). With ``max_distance`` the
        search stops there: a query whose nearest pose is farther gets dist = inf,
        index = -1 (exact: then no pose lies within max_distance).

        With ``thresholds`` (a sequence of ε [rad]) the answer is only guaranteed to
        *decide* them: ``within(dist, ε)`` equals the exact nearest distance's for every
        ε given, and dist is an upper bound on it (the pose at ``index`` is that close).
        Queries whose certified interval [lower, best] contains no ε are not refined:
        this is all cov1 needs, and it saves most of the certification work
        (see :meth:`_decide`). ``thresholds=[]`` is the same as None.
        """
        t = np.asarray(positions, np.float64).reshape(-1, 3)
        q = _unit(quats)
        m = len(t)
        dist = np.full(m, np.inf)
        index = np.full(m, -1, np.int64)
        if m == 0 or self.n == 0:
            return dist, index
        x = _embed(t, q, self.omega)
        ub = np.inf if max_distance is None else float(_tie(max_distance)) * (1 + 1e-12)
        if thresholds is not None:
            te = _tie(np.atleast_1d(np.asarray(thresholds, np.float64)))
            if max_distance is not None:  # thresholds past the cap are decided by the cap itself
                te = np.r_[te[te <= ub], float(_tie(max_distance))]
            te = np.unique(te[~np.isnan(te)])
        if thresholds is not None and len(te):
            dist, index = self._decide(t, q, x, te)
            if max_distance is not None:
                far = ~within(dist, max_distance)
                dist[far], index[far] = np.inf, -1
            else:  # uncapped: still name a pose for every query (any pose is an upper bound; all are > max ε)
                none = np.flatnonzero(index < 0)
                self._knn(t, q, x, none, 1, np.inf, _APPROX_EPS, dist, index, np.zeros(m))
            return dist, index
        k = min(_K, 2 * self.n)
        dE, jj = self.tree.query(x, k=k, distance_upper_bound=ub, workers=self.workers)
        dE, jj = dE.reshape(m, k), jj.reshape(m, k)
        valid = jj < 2 * self.n
        j = np.where(valid, jj % self.n, 0)
        r = np.where(valid, self._exact(t, q, j), np.inf)
        b = np.argmin(r, axis=1)
        rows = np.arange(m)
        dist, index = r[rows, b], np.where(valid[rows, b], j[rows, b], -1)
        # every unseen pose has d_E >= d_k (or > ub when fewer than k were found), so rho >= that
        lower = np.where(valid[:, -1], dE[:, -1], np.inf)
        unsure = (dist > lower) & (k < 2 * self.n)
        todo = np.flatnonzero(unsure)
        if len(todo):  # certify the rest on the Euclidean ball of radius "best so far" (a superset)
            rad = np.minimum(dist[todo], ub) * (1 + 1e-12) + 1e-15
            self._ball(t, q, x, todo, rad, dist, index, np.zeros(m))
        if max_distance is not None:
            far = ~within(dist, max_distance)
            dist[far], index[far] = np.inf, -1
        return dist, index

    def _score(self, t, q, rows, cols, best, bidx):
        """Exact ρ of (query row, indexed pose col) pairs; keeps each row's smallest in best/bidx."""
        if len(rows) == 0:
            return
        d = rho(t[rows], q[rows], self.t[cols], self.q[cols], omega=self.omega)
        order = np.lexsort((d, rows))
        rows, cols, d = rows[order], cols[order], d[order]
        first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
        r, c, d = rows[first], cols[first], d[first]
        better = d < best[r]
        best[r[better]], bidx[r[better]] = d[better], c[better]

    def _knn(self, t, q, x, rows, k, ub, eps, best, bidx, lower):
        """k Euclidean neighbours of x[rows] within ub ((1+eps)-approximate); scores them, raises lower.

        Lower bound: an unseen pose p has d_E(p) >= d_k / (1 + eps) (scipy's documented
        guarantee for the k-th neighbour; d_k := ub when fewer than k lie within ub), and
        rho(p) >= d_E(p). A factor (1 - 1e-12) absorbs the rounding of both distances.
        """
        if len(rows) == 0:
            return np.zeros(0, np.int64)
        k = min(k, 2 * self.n)
        dE, jj = self.tree.query(x[rows], k=k, eps=eps, distance_upper_bound=ub, workers=self.workers)
        dE, jj = dE.reshape(len(rows), k), jj.reshape(len(rows), k)
        ok = jj < 2 * self.n
        self._score(t, q, np.repeat(rows, k)[ok.ravel()], (jj[ok] % self.n).astype(np.int64), best, bidx)
        dk = np.where(ok[:, -1], dE[:, -1], ub)
        lower[rows] = np.maximum(lower[rows], dk / (1.0 + eps) * (1 - 1e-12))
        return jj[:, 0]

    def _ball(self, t, q, x, rows, r, best, bidx, lower):
        """All poses with d_E <= r of x[rows] (a superset of the ρ-ball of radius r), scored exactly.

        r : a radius, or one per row."""
        if len(rows) == 0:
            return
        lists = self.tree.query_ball_point(x[rows], r, workers=self.workers)
        lens = np.fromiter((len(a) for a in lists), np.int64, len(lists))
        if lens.sum():
            cols = np.concatenate([np.asarray(a, np.int64) for a in lists]) % self.n
            self._score(t, q, np.repeat(rows, lens), cols, best, bidx)
        lower[rows] = np.maximum(lower[rows], r * (1 - 1e-12))

    def _decide(self, t, q, x, te):
        """(best ρ, its index) per query, deciding best <= e exactly for every e in te (sorted tie values).

        Invariant: every indexed pose not yet scored for query i has ρ >= lower[i], so the
        exact nearest distance is min(best[i], >= lower[i]); e is decided for i once
        best[i] <= e (a witness) or lower[i] > e (a proof: nothing unscored can reach e).
        1. One (1+a)-approximate nearest neighbour within (1+a)·max(te), for all queries:
           a witness for most positives and a lower bound d/(1+a) for the far ones.
        2. Per threshold, largest first, for the queries still undecided there: exact k-NN
           within e(1+1e-9) (decides e when fewer than k lie within: then lower > e, which
           decides every smaller threshold as well), and a full Euclidean ball of that
           radius for the few that remain (always decides e).
        """
        m = len(t)
        best = np.full(m, np.inf)
        bidx = np.full(m, -1, np.int64)
        lower = np.zeros(m)
        a = _APPROX_EPS
        ub = float(te[-1]) * (1 + 1e-9) * (1 + a)
        first = cKDTree(x, leafsize=64).indices if m > 1 else np.arange(m)  # queries in spatial order (cache locality)
        j0 = np.empty(m, np.int64)
        j0[first] = self._knn(t, q, x, first, 1, ub, a, best, bidx, lower)
        # later stages visit queries in the tree order of their first neighbour (cache locality; same results)
        pos = np.empty(len(self.tree.indices), np.int64)
        pos[self.tree.indices] = np.arange(len(self.tree.indices))
        order = np.argsort(np.where(j0 < 2 * self.n, pos[np.minimum(j0, 2 * self.n - 1)], 2 * self.n), kind="stable")
        # largest threshold first: its full searches then decide the smaller ones too
        for e in te[::-1]:
            rows = order[(best[order] > e) & (lower[order] <= e)]
            r = float(e) * (1 + 1e-9)
            self._knn(t, q, x, rows, _K_STAGE, r, 0.0, best, bidx, lower)
            rows = rows[(best[rows] > e) & (lower[rows] <= e)]
            self._ball(t, q, x, rows, r, best, bidx, lower)
        return best, bidx

    def pairs_within(self, positions, quats, eps: float, *, batch: int = 20000) -> tuple[np.ndarray, np.ndarray]:
        """All (query i, indexed j) with ρ ≤ eps, as two int64 arrays (sorted by i)."""
        t = np.asarray(positions, np.float64).reshape(-1, 3)
        q = _unit(quats)
        out_i, out_j = [], []
        if self.n == 0 or len(t) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        r = float(_tie(eps)) * (1 + 1e-12)
        for s in range(0, len(t), batch):
            xb = _embed(t[s : s + batch], q[s : s + batch], self.omega)
            sdm = cKDTree(xb).sparse_distance_matrix(self.tree, r, output_type="ndarray")
            i, j = sdm["i"].astype(np.int64), sdm["j"].astype(np.int64) % self.n
            key = np.unique(i * self.n + j)  # a pose may come in through both signs
            i, j = key // self.n, key % self.n
            d = rho(t[s + i], q[s + i], self.t[j], self.q[j], omega=self.omega)
            keep = within(d, eps)
            out_i.append(i[keep] + s)
            out_j.append(j[keep])
        return np.concatenate(out_i), np.concatenate(out_j)


# --------------------------------------------------------------------------- coverage


def cov1(ref_to_sample_dist: np.ndarray, eps) -> np.ndarray | float:
    """cov1_ε from the exact nearest-sample distance [rad] of every reference grasp.

    ``eps`` a float or a sequence [rad]; returns a float or an array like it.
    An empty reference gives NaN.
    """
    d = np.asarray(ref_to_sample_dist, np.float64)
    e = np.atleast_1d(np.asarray(eps, np.float64))
    if len(d) == 0:
        val = np.full(len(e), np.nan)
    else:
        ds = np.sort(d)
        val = np.searchsorted(ds, _tie(e), side="right") / len(d)
    return float(val[0]) if np.ndim(eps) == 0 else val


def nearest_sample_distance(
    ref_t, ref_q, samp_t, samp_q, *, omega: float = OMEGA, max_distance=None, thresholds=None, workers=-1
) -> np.ndarray:
    """(|R|,) exact ρ [rad] from each reference grasp to its nearest sample (inf if none / beyond max).

    With ``thresholds``: exact only as far as deciding ρ ≤ ε for those ε (see :meth:`PoseIndex.nearest`).
    """
    idx = PoseIndex(samp_t, samp_q, omega=omega, workers=workers)
    return idx.nearest(ref_t, ref_q, max_distance=max_distance, thresholds=thresholds)[0]


def cov2_from_distances(ref_to_sample_dist: np.ndarray) -> float:
    """cov2 = exp(−max_g d(g)) from the exact, uncapped nearest-sample distances d [rad] of R.

    NaN for an empty R; 0 when some d is ∞ (no samples). The distances must be exact
    (:meth:`PoseIndex.nearest` without ``thresholds`` or ``max_distance``).
    """
    d = np.asarray(ref_to_sample_dist, np.float64)
    return float(np.exp(-d.max())) if len(d) else float("nan")


def cov3_from_distances(ref_to_sample_dist: np.ndarray) -> float:
    """cov3 = exp(−mean_g d(g)) from the exact, uncapped nearest-sample distances d [rad] of R (NaN / 0 as cov2)."""
    d = np.asarray(ref_to_sample_dist, np.float64)
    return float(np.exp(-d.mean())) if len(d) else float("nan")


def cov2(ref_t, ref_q, samp_t, samp_q, *, omega: float = OMEGA, workers=-1) -> float:
    """The paper's cov2(X, R) = exp(−max_{g∈R} min_{x∈X} ρ(x, g)); ref = R, samp = X (see the module docstring)."""
    return cov2_from_distances(nearest_sample_distance(ref_t, ref_q, samp_t, samp_q, omega=omega, workers=workers))


def cov3(ref_t, ref_q, samp_t, samp_q, *, omega: float = OMEGA, workers=-1) -> float:
    """The paper's cov3(X, R) = exp(−(1/|R|) Σ_{g∈R} min_{x∈X} ρ(x, g)); ref = R, samp = X."""
    return cov3_from_distances(nearest_sample_distance(ref_t, ref_q, samp_t, samp_q, omega=omega, workers=workers))


def assignment_coverage(ref_t, ref_q, samp_t, samp_q, *, omega: float = OMEGA, workers=-1) -> float:
    """Share of R that is the ρ-nearest member of R of some sample (NaN for an empty R)."""
    if len(ref_t) == 0:
        return float("nan")
    _, idx = PoseIndex(ref_t, ref_q, omega=omega, workers=workers).nearest(samp_t, samp_q)
    return float(len(np.unique(idx[idx >= 0])) / len(ref_t))


class GridCells:
    """Nearest dense-grid pose (cell) of arbitrary poses, under ρ.

    step [m] lattice spacing; grid_quats (O,4) the SO(3) grid (w,x,y,z). The nearest
    grid pose of (t, q) is (round(t / step), argmax_o |⟨q, q_o⟩|): ρ's two terms are
    minimised independently over the product lattice × SO(3) grid (exact; ties broken
    arbitrarily). Lattice points outside an orientation's grid bound are provably
    ``empty`` poses, so they are cells of failures.
    """

    def __init__(self, step: float, grid_quats: np.ndarray):
        self.step = float(step)
        g = _unit(grid_quats)
        self.num_orientations = len(g)
        self._tree = cKDTree(np.concatenate([g, -g]))

    def assign(self, positions, quats) -> tuple[np.ndarray, np.ndarray]:
        """-> (orientation (N,) int64, lattice index (N,3) int64)."""
        _, j = self._tree.query(_unit(quats), k=1, workers=-1)
        ijk = np.rint(np.asarray(positions, np.float64).reshape(-1, 3) / self.step).astype(np.int64)
        return np.asarray(j, np.int64) % self.num_orientations, ijk

    def keys(self, positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
        """(N,) int64 cell keys (:func:`cell_keys`) of poses: equal keys, same grid cell."""
        return cell_keys(*self.assign(positions, quats), self.num_orientations)


def cell_keys(orientation: np.ndarray, ijk: np.ndarray, num_orientations: int) -> np.ndarray:
    """Pack grid cells (orientation index, lattice index) into one int64 key each, without collisions.

    The orientation takes ceil(log2(num_orientations)) bits (the grid's level fixes it, so
    keys of one grid compare across calls) and each lattice axis an equal share of the
    other 63 bits, offset to be non-negative: at L = 3 (36,864 orientations) 15 bits, so
    |index| < 2^14 (± 82 m at 5 mm). Raises SpecError beyond that.
    """
    o = np.asarray(orientation, np.int64).reshape(-1)
    ijk = np.asarray(ijk, np.int64).reshape(-1, 3)
    n_o = int(num_orientations)
    if n_o < 1:
        raise SpecError(f"num_orientations must be >= 1, got {num_orientations}")
    if o.size and (o.min() < 0 or o.max() >= n_o):
        raise SpecError(f"orientation index outside [0, {n_o})")
    bits_o = max(1, (n_o - 1).bit_length())
    bits = (63 - bits_o) // 3
    half = 1 << (bits - 1)
    if ijk.size and (ijk.min() < -half or ijk.max() >= half):
        raise SpecError(f"lattice index beyond ±2^{bits - 1}: the poses lie too far from the object origin for this grid step and level")
    u = ijk + half
    return (((o << bits) | u[:, 0]) << bits | u[:, 1]) << bits | u[:, 2]


def cell_coverage(ref_keys: np.ndarray, sample_keys: np.ndarray) -> float:
    """Share of reference cells (unique :func:`cell_keys`) that hold a sample's cell (NaN for an empty R)."""
    ref = np.unique(ref_keys)
    if len(ref) == 0:
        return float("nan")
    return float(np.isin(ref, sample_keys).sum() / len(ref))


def precision(sample_success: np.ndarray) -> float:
    """Share of samples that succeeded (bool labels); NaN for no samples."""
    s = np.asarray(sample_success, bool)
    return float(s.mean()) if len(s) else float("nan")


def grid_precision(ref_keys: np.ndarray, sample_keys: np.ndarray) -> float:
    """Share of samples whose grid cell is a successful grid grasp (estimate of precision)."""
    s = np.asarray(sample_keys)
    return float(np.isin(s, ref_keys).mean()) if len(s) else float("nan")


def missed_grasps(ref_to_sample_dist: np.ndarray, k: int = 20) -> np.ndarray:
    """Indices of the k reference grasps farthest (exact ρ) from every sample, farthest first."""
    d = np.asarray(ref_to_sample_dist, np.float64)
    k = min(int(k), len(d))
    idx = np.argpartition(-d, k - 1)[:k] if k else np.zeros(0, np.int64)
    return idx[np.argsort(-d[idx], kind="stable")]


def coverage_report(
    ref_t,
    ref_q,
    samp_t,
    samp_q,
    eps,
    *,
    omega: float = OMEGA,
    grid: GridCells | None = None,
    sample_success: np.ndarray | None = None,
    workers: int = -1,
) -> dict:
    """cov1 per ε, cov2, cov3, cell coverage (needs ``grid``), assignment coverage, precision, as a JSON-able dict.

    eps : sequence of ε [rad]. omega [rad/m] : ρ's weight. ``sample_success`` : (|S|,) bool
    simulation labels, if any. One exact, uncapped nearest-sample query per reference
    grasp serves cov1, cov2 and cov3; ``max_nearest_distance`` / ``mean_nearest_distance``
    are its max and mean [rad] (None for an empty R or no samples). NaN (empty R) stays
    NaN here; :func:`graspgrid.scoring.evaluation.json_safe` makes it null.
    """
    omega = omega_value(omega)
    eps = [float(e) for e in np.atleast_1d(eps)]
    d = nearest_sample_distance(ref_t, ref_q, samp_t, samp_q, omega=omega, workers=workers)
    out = {
        "rho_unit": rho_unit(omega),
        "omega": omega,
        "references": int(len(ref_t)),
        "samples": int(len(samp_t)),
        "cov1": {f"{e:.6g}": c for e, c in zip(eps, map(float, np.atleast_1d(cov1(d, eps))))},
        "cov2": cov2_from_distances(d),
        "cov3": cov3_from_distances(d),
        "max_nearest_distance": float(d.max()) if len(d) and np.isfinite(d.max()) else None,
        "mean_nearest_distance": float(d.mean()) if len(d) and np.isfinite(d.max()) else None,
        "cell_coverage": None,
        "assignment_coverage": assignment_coverage(ref_t, ref_q, samp_t, samp_q, omega=omega, workers=workers),
        "precision": precision(sample_success) if sample_success is not None else None,
        "grid_precision": None,
    }
    if grid is not None:
        rk = grid.keys(ref_t, ref_q)
        sk = grid.keys(samp_t, samp_q)
        out["cell_coverage"] = cell_coverage(rk, sk)
        out["grid_precision"] = grid_precision(rk, sk)
    return out
