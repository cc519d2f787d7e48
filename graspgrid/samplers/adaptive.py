"""``adaptive``: a simulation-guided sampler — draw a batch, simulate it, draw the next batch from what held.

The paper's samplers draw every pose from a fixed distribution, so past the first few
thousand samples most of what they simulate lands where a held grasp already is (or where
nothing holds). This sampler spends its simulations on poses that are likely to hold *and*
are far, under ρ, from every pose simulated so far. Each batch of ``batch`` poses is

1. **explore** (a share ``explore`` of the batch; all of it until something held): feasible
   candidates from the paper's best samplers (``explorers``, default antipodal(π/6, 0) —
   the most precise — and approach(π/2, 0) — the widest reach; equal shares);
2. **local** (the rest): perturbations of held grasps in SE(3). A parent is drawn among the
   held grasps with weight 1 / (1 + simulated grasps within 2ε of it) — inverse local
   density, so sparse parts of the held set grow first; the child is the parent moved by a
   Gaussian translation (object frame) and a Gaussian rotation vector (hand frame) whose
   typical ρ size is ``step``·ε. ``step`` is adapted after every batch towards the target
   held share ``target`` of the local children (larger steps while they hold, smaller when
   they fail: the success region's local thickness sets the scale);
3. **screen** and **spread**: every feasible candidate gets d, its exact ρ to the nearest
   simulated pose (capped at 2ε), and p, a kNN estimate of its chance to hold — the held
   share of the simulated poses within ε, shrunk towards a prior (the local children's
   held share so far, or the explorers') with weight 2. Candidates with d < ``repulsion``·ε
   are dropped (nothing is simulated twice in one neighbourhood), so are those with
   p < ``screen`` when at least 2 labelled poses are near. The batch is chosen greedily by
   p·d/2ε, each pick removing the candidates within ``repulsion``·ε of it, so the batch
   is spread as well.

ε (``eps``, ρ [rad] under ω = ``omega`` [rad/m], default 20 mm-deg under the paper's
ω = π/360 rad per mm) is the scale of coverage the sampler aims at: a held grasp "covers"
its ε-ball, so new held grasps are worth most about ε apart. With ``explore = 1`` and no
local moves it is the *screened explorer* variant (the paper's samplers with repulsion and
the kNN screen), with ``repulsion = 0`` and ``screen = 0`` plain local search.

Interface: like the paper's samplers (``name``, ``PARAMS``, ``params``, ``candidates(m)``, a
seeded Generator, ``qmc`` for every uniform stream: the explorers' and the perturbations'),
plus the feedback loop: :meth:`propose` (``batch`` feasible, screened poses to simulate)
and :meth:`observe` (their labels). :func:`run_adaptive` drives it with any simulate
callable and counts every simulation and CPU-second. Deterministic: the same seed, batch
size and labels give the same poses (all randomness from the seeded streams; the kNN
structures are exact or order-stable), so the same grasps on any number of workers.

Units: positions [m], quaternions (w, x, y, z) of the ACRONYM hand frame in the object frame,
ρ [rad], ω [rad/m].
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import ndtri

from graspgrid.errors import SpecError
from graspgrid.samplers.base import UniformStream, draw_feasible

if TYPE_CHECKING:
    from graspgrid.filtering.exact import Classifier
    from graspgrid.grippers.description import GripperDescription
    from graspgrid.objects.mesh import GraspObject

# ρ's weight under the paper's reading: 1 mm of translation == a rotation by 1° (π/360 rad of arccos|<q,q'>|).
# Equal to graspgrid.scoring.metrics.OMEGA_PAPER (scoring sits above samplers, so it is not imported; tested).
OMEGA_PAPER = (math.pi / 360.0) / 1e-3
EPS_20 = 20 * math.pi / 360.0  # 20 mm-deg under OMEGA_PAPER [rad]
DEFAULT_EXPLORERS = ("antipodal(pi/6,0)", "approach(pi/2,0)")
OVERSAMPLE = 4  # local candidates drawn per local slot (screening and spreading discard most)
PRIOR_WEIGHT = 2.0  # pseudo-counts of the kNN estimate's prior
STEP_RANGE = (0.25, 4.0)  # bounds of the adapted step [× ε]
STEP_GAIN = 1.5  # log-step change per unit of (held share − target)


def _unit(q: np.ndarray) -> np.ndarray:
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def half_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """arccos|<q1, q2>| [rad], row-wise (broadcasting), numerically stable near 0 (as in scoring.metrics)."""
    d = np.sum(q1 * q2, axis=-1)
    s = np.where(d < 0, -1.0, 1.0)[..., None]
    a, b = q1 - s * q2, q1 + s * q2
    return 2.0 * np.arctan2(np.sqrt((a * a).sum(-1)), np.sqrt((b * b).sum(-1)))


def rho(t1, q1, t2, q2, omega: float) -> np.ndarray:
    """ρ [rad] = ω‖t1 − t2‖ + arccos|<q1, q2>|, broadcasting (t [m] (...,3), unit q (...,4))."""
    return omega * np.linalg.norm(t1 - t2, axis=-1) + half_angle(q1, q2)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (n,4) w,x,y,z quaternions."""
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=1,
    )


def quat_exp(v: np.ndarray) -> np.ndarray:
    """Unit quaternions (n,4) of rotation vectors v (n,3) [rad] (axis · angle)."""
    ang = np.linalg.norm(v, axis=1)
    s = np.where(ang > 1e-12, np.sin(ang / 2) / np.maximum(ang, 1e-12), 0.5)
    return np.concatenate([np.cos(ang / 2)[:, None], v * s[:, None]], axis=1)


class RhoSet:
    """A growing pose set with exact ρ-radius queries: a cKDTree on the R^7 embedding (ω t, ±q).

    The embedding's Euclidean distance is ≤ ρ, so a Euclidean ball of radius r holds every
    pose within ρ ≤ r; candidates are then scored exactly. Rebuilt by :meth:`add` (cheap at
    the sizes here: one tree per batch).
    """

    def __init__(self, omega: float):
        self.omega = float(omega)
        self.t = np.zeros((0, 3))
        self.q = np.zeros((0, 4))
        self.tree: Any = None

    def __len__(self) -> int:
        return len(self.t)

    def add(self, t: np.ndarray, q: np.ndarray) -> None:
        self.t = np.concatenate([self.t, t])
        self.q = np.concatenate([self.q, _unit(q)])
        x = np.concatenate([self.omega * self.t, self.q], axis=1)
        x2 = np.concatenate([x, x * np.r_[1, 1, 1, -1, -1, -1, -1]])
        self.tree = cKDTree(x2) if len(x2) else None

    def neighbours(self, t: np.ndarray, q: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(query rows, set rows, ρ) of every pair with ρ ≤ r, sorted by query row then set row."""
        if self.tree is None or len(t) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        x = np.concatenate([self.omega * t, _unit(q)], axis=1)
        lists = self.tree.query_ball_point(x, r * (1 + 1e-9), return_sorted=True)
        lens = np.fromiter((len(a) for a in lists), np.int64, len(lists))
        if not lens.sum():
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        i = np.repeat(np.arange(len(t)), lens)
        j = np.concatenate([np.asarray(a, np.int64) for a in lists if len(a)]) % len(self.t)
        key = np.unique(i * len(self.t) + j)  # a pose can come in through both signs of q
        i, j = key // len(self.t), key % len(self.t)
        d = rho(t[i], _unit(q[i]), self.t[j], self.q[j], self.omega)
        keep = d <= r
        return i[keep], j[keep], d[keep]


class AdaptiveSampler:
    """See the module docstring. ``rng`` seeds everything; the explorers get child streams."""

    name = "adaptive"
    PARAMS = ("explore", "explorers", "eps", "omega", "step", "target", "repulsion", "screen", "qmc")

    def __init__(
        self,
        obj: GraspObject,
        gripper: GripperDescription,
        rng: np.random.Generator,
        explore: float = 0.2,
        explorers: Sequence[str] = DEFAULT_EXPLORERS,
        eps: float = EPS_20,
        omega: float = OMEGA_PAPER,
        step: float = 1.0,
        target: float = 0.5,
        repulsion: float = 1.0,
        screen: float = 0.15,
        qmc: str = "none",
    ):
        from graspgrid.samplers import CONFIGURATIONS, make_sampler  # the package imports this module

        for name, v, lo, hi in (
            ("explore", explore, 0, 1),
            ("target", target, 0, 1),
            ("screen", screen, 0, 1),
            ("repulsion", repulsion, 0, 10),
        ):
            if not isinstance(v, (int, float)) or not lo <= float(v) <= hi:
                raise SpecError(f"{name} must be a number in [{lo}, {hi}], got {v!r}")
        for name, v in (("eps", eps), ("omega", omega), ("step", step)):
            if not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise SpecError(f"{name} must be a finite number > 0, got {v!r}")
        explorers = tuple(explorers)
        if not explorers or any(e not in CONFIGURATIONS for e in explorers):
            raise SpecError(f"explorers must be a non-empty list of {sorted(CONFIGURATIONS)}, got {list(explorers)!r}")
        self.obj, self.gripper = obj, gripper
        self.explore, self.eps, self.omega = float(explore), float(eps), float(omega)
        self.step, self.target, self.repulsion, self.screen = float(step), float(target), float(repulsion), float(screen)
        self.params = {
            "explore": self.explore,
            "explorers": list(explorers),
            "eps": self.eps,
            "omega": self.omega,
            "step": self.step,
            "target": self.target,
            "repulsion": self.repulsion,
            "screen": self.screen,
            "qmc": qmc,
        }
        seeds = np.random.SeedSequence(int(rng.integers(0, 2**63 - 1))).spawn(len(explorers))
        self.explorers = []
        for label, ss in zip(explorers, seeds):
            sampler, p = CONFIGURATIONS[label]
            self.explorers.append(make_sampler(sampler, obj, gripper, seed=ss, params={**p, "qmc": qmc}))
        self.stream = UniformStream(7, rng, qmc)  # parent choice 1, translation 3, rotation 3
        self.sims = RhoSet(self.omega)  # every simulated pose
        self.success = np.zeros(0, bool)
        self.held_rows = np.zeros(0, np.int64)  # rows of self.sims that held
        self.density = np.zeros(0)  # simulated poses within 2ε of each held one
        self.stats = {"local": [0, 0], "explore": [0, 0]}  # simulated, held per source
        self._pending: np.ndarray | None = None  # source (True = local) of the last proposal

    # ------------------------------------------------------------------ proposals

    def _explore(self, m: int, feasibility: Classifier, max_attempts: int) -> tuple[np.ndarray, np.ndarray, int]:
        """About m feasible explorer poses (equal shares, explorer order), and the candidates drawn."""
        ts, qs, drawn = [], [], 0
        k = len(self.explorers)
        for i, s in enumerate(self.explorers):
            share = m // k + (1 if i < m % k else 0)
            if share:
                r = draw_feasible(s, feasibility, share, max_attempts=max_attempts)
                ts.append(r.positions)
                qs.append(r.quats)
                drawn += r.attempts
        return np.concatenate(ts) if ts else np.zeros((0, 3)), np.concatenate(qs) if qs else np.zeros((0, 4)), drawn

    def _local(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """m perturbations of held grasps (parents by inverse local density), before filtering."""
        u = self.stream.draw(m)
        w = 1.0 / (1.0 + self.density)
        cdf = np.cumsum(w) / w.sum()
        parent = self.held_rows[np.minimum(np.searchsorted(cdf, u[:, 0], side="right"), len(cdf) - 1)]
        z = ndtri(np.clip(u[:, 1:], 1e-12, 1 - 1e-12))  # standard normals
        # per-axis std such that E[ω‖Δt‖] ≈ E[θ/2] ≈ step·ε/2 (E‖N(0, I3)‖ ≈ 1.6): a typical move of ρ ≈ step·ε
        sig_t = self.step * self.eps / (2 * 1.6 * self.omega)
        sig_r = self.step * self.eps / 1.6
        t = self.sims.t[parent] + sig_t * z[:, :3]
        q = _unit(quat_mul(self.sims.q[parent], quat_exp(sig_r * z[:, 3:])))
        return t, q

    def candidates(self, m: int) -> tuple[np.ndarray, np.ndarray, int]:
        """About m unfiltered candidates of the current mixture (the paper samplers' interface)."""
        n_loc = 0 if not len(self.held_rows) else int(round((1 - self.explore) * m))
        ts, qs, drawn = [], [], 0
        if n_loc:
            t, q = self._local(n_loc)
            ts.append(t)
            qs.append(q)
            drawn += n_loc
        k = len(self.explorers)
        for i, s in enumerate(self.explorers):
            share = (m - n_loc) // k + (1 if i < (m - n_loc) % k else 0)
            if share:
                t, q, d = s.candidates(share)
                ts.append(t)
                qs.append(q)
                drawn += d
        return np.concatenate(ts), np.concatenate(qs), drawn

    def _knn(self, t: np.ndarray, q: np.ndarray, prior: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(d: ρ to the nearest simulated pose capped at 2ε, p: shrunk held share within ε, labelled count within ε)."""
        cap = 2 * self.eps
        d = np.full(len(t), cap)
        i, j, r = self.sims.neighbours(t, q, cap)
        if len(i):
            np.minimum.at(d, i, r)
        near = r <= self.eps
        n = np.bincount(i[near], minlength=len(t)).astype(float)
        h = np.bincount(i[near], weights=self.success[j[near]].astype(float), minlength=len(t))
        p = (h + PRIOR_WEIGHT * prior) / (n + PRIOR_WEIGHT)
        return d, p, n

    def propose(self, feasibility: Classifier, batch: int, *, max_attempts: int = 200_000) -> tuple[np.ndarray, np.ndarray, int]:
        """Up to ``batch`` feasible, screened, spread poses to simulate next, and the candidates drawn for them.

        Fewer than ``batch`` only when the screens leave fewer; :class:`SpecError` (from the
        explorers' bounded draw) when ``max_attempts`` explorer candidates give no feasible pose.
        """
        if batch < 1:
            raise SpecError(f"batch must be >= 1, got {batch}")
        have_held = len(self.held_rows) > 0
        n_exp = batch if not have_held else int(round(self.explore * batch))
        n_loc = batch - n_exp
        parts_t, parts_q, src, drawn = [], [], [], 0
        if n_loc:
            t, q = self._local(OVERSAMPLE * n_loc)
            drawn += len(t)
            ok = feasibility.classify(t, q) == 0  # Outcome.FEASIBLE
            parts_t.append(t[ok])
            parts_q.append(q[ok])
            src.append(np.ones(int(ok.sum()), bool))
        # explorers: their own share, plus a reserve that fills local slots the screens leave empty
        te, qe, de = self._explore(max(1, 2 * n_exp + (n_loc if have_held else 0)), feasibility, max_attempts)
        drawn += de
        parts_t.append(te)
        parts_q.append(qe)
        src.append(np.zeros(len(te), bool))
        T, Q, S = np.concatenate(parts_t), np.concatenate(parts_q), np.concatenate(src)
        loc_rate = self._rate("local", 0.5)
        exp_rate = self._rate("explore", 0.3)
        d, p, n = self._knn(T, Q, np.where(S, loc_rate, exp_rate))
        keep = d >= self.repulsion * self.eps
        if self.screen > 0:
            keep &= ~((n >= 2) & (p < self.screen))
        idx = np.flatnonzero(keep)
        score = p[idx] * d[idx] / (2 * self.eps)
        # local slots first (their own quota), then the explorers' quota, then whatever is best
        chosen = self._greedy(T, Q, idx, score, S[idx], n_loc, n_exp, batch)
        self._pending = S[chosen]
        return T[chosen], Q[chosen], drawn

    def _greedy(self, T, Q, idx, score, local, n_loc, n_exp, batch) -> np.ndarray:
        """Greedy picks by score, each removing the candidates within repulsion·ε of it (stable order)."""
        order = idx[np.argsort(-score, kind="stable")]
        is_loc = dict(zip(idx.tolist(), local.tolist()))
        alive = np.ones(len(T), bool)
        r = self.repulsion * self.eps
        picked: list[int] = []
        quota = {True: n_loc, False: n_exp}
        for phase in (0, 1):  # phase 0 respects the quotas, phase 1 fills the batch
            for c in order:
                if len(picked) >= batch:
                    break
                if not alive[c] or (phase == 0 and quota[is_loc[c]] <= 0):
                    continue
                picked.append(int(c))
                quota[is_loc[c]] -= 1
                alive[c] = False
                if r > 0:
                    alive &= rho(T, Q, T[c], Q[c], self.omega) >= r
        return np.asarray(picked, np.int64)

    def _rate(self, source: str, default: float) -> float:
        s, h = self.stats[source]
        return (h + 1.0) / (s + 2.0) if s else default

    # ------------------------------------------------------------------ feedback

    def observe(self, t: np.ndarray, q: np.ndarray, success: np.ndarray) -> None:
        """Labels of the last :meth:`propose` (same rows): updates the sets, densities and the step."""
        success = np.asarray(success, bool)
        if len(t) != len(success) or len(q) != len(t):
            raise SpecError(f"observe: {len(t)} positions, {len(q)} quaternions, {len(success)} labels")
        src = self._pending if self._pending is not None and len(self._pending) == len(t) else np.zeros(len(t), bool)
        self._pending = None
        base = len(self.sims)
        self.sims.add(np.asarray(t, float), np.asarray(q, float))
        self.success = np.concatenate([self.success, success])
        self.held_rows = np.concatenate([self.held_rows, base + np.flatnonzero(success)])
        for name, m in (("local", src), ("explore", ~src)):
            self.stats[name][0] += int(m.sum())
            self.stats[name][1] += int((success & m).sum())
        if src.any():  # adapt the step to the local children's held share
            rate = float(success[src].mean())
            self.step = float(np.clip(self.step * math.exp(STEP_GAIN * (rate - self.target)), *STEP_RANGE))
        if len(self.held_rows):
            i, _, _ = self.sims.neighbours(self.sims.t[self.held_rows], self.sims.q[self.held_rows], 2 * self.eps)
            self.density = np.bincount(i, minlength=len(self.held_rows)).astype(float) - 1.0  # minus itself


@dataclass
class AdaptiveRun:
    """What :func:`run_adaptive` simulated, in order: positions (n,3) [m], quats (n,4), success (n,), and its costs."""

    positions: np.ndarray
    quats: np.ndarray
    success: np.ndarray
    local: np.ndarray  # (n,) bool: from a local move (else from an explorer)
    batches: list[dict] = field(default_factory=list)  # per batch: sims, held, candidates, CPU-s by phase, step
    stop: str = ""  # "sims", "held", "budget", "exhausted" or "caller"

    @property
    def held(self) -> int:
        return int(self.success.sum())


def run_adaptive(
    sampler: AdaptiveSampler,
    feasibility: Classifier,
    simulate: Callable[[np.ndarray, np.ndarray], np.ndarray],
    *,
    sims: int,
    batch: int = 500,
    held: int | None = None,
    budget_s: float | None = None,
    max_attempts: int = 200_000,
    progress: Callable[[AdaptiveRun], object] | None = None,
) -> AdaptiveRun:
    """Propose, simulate, observe, until ``sims`` simulations, ``held`` held grasps or ``budget_s`` CPU-seconds.

    ``progress(run)`` is called after every batch; a truthy return stops the run (stop = "caller").

    ``simulate(t (k,3), q (k,4)) -> (k,) bool`` labels poses (any backend: in-process MuJoCo,
    Ray workers); its CPU-seconds are counted when it runs in this process (process time),
    else it should return after the work and the caller adds the workers' CPU. Every phase's
    process CPU-seconds go into ``batches``: ``propose_cpu_s`` (sampling, filtering, the kNN
    model), ``sim_cpu_s``, ``observe_cpu_s``. The last batch is cut to the ``sims`` budget.
    Bad input raises :class:`SpecError` naming it; no feasible pose after ``max_attempts``
    explorer candidates too (with the count).
    """
    for name, v in (("sims", sims), ("batch", batch)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
            raise SpecError(f"{name} must be an integer > 0, got {v!r}")
    if held is not None and (isinstance(held, bool) or not isinstance(held, (int, np.integer)) or held <= 0):
        raise SpecError(f"held (n) must be an integer > 0, got {held!r}")
    if budget_s is not None and not (isinstance(budget_s, (int, float)) and math.isfinite(budget_s) and budget_s > 0):
        raise SpecError(f"budget_s must be a number > 0, got {budget_s!r}")
    out = AdaptiveRun(np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, bool), np.zeros(0, bool))
    cpu = 0.0
    while True:
        if len(out.success) >= sims:
            out.stop = "sims"
            break
        if held is not None and out.held >= held:
            out.stop = "held"
            break
        if budget_s is not None and cpu >= budget_s:
            out.stop = "budget"
            break
        c0 = time.process_time()
        try:
            t, q, drawn = sampler.propose(feasibility, min(batch, sims - len(out.success)), max_attempts=max_attempts)
        except SpecError as e:
            if len(out.success):
                out.stop = "exhausted"
                break
            raise SpecError(f"no feasible grasp for this object and gripper: {e}") from None
        c1 = time.process_time()
        if not len(t):
            out.stop = "exhausted"
            break
        src = sampler._pending.copy() if sampler._pending is not None else np.zeros(len(t), bool)
        ok = np.asarray(simulate(t, q), bool)
        c2 = time.process_time()
        sampler.observe(t, q, ok)
        c3 = time.process_time()
        out.positions = np.concatenate([out.positions, t])
        out.quats = np.concatenate([out.quats, q])
        out.success = np.concatenate([out.success, ok])
        out.local = np.concatenate([out.local, src])
        cpu += c3 - c0
        out.batches.append(
            {
                "sims": int(len(out.success)),
                "held": out.held,
                "batch_sims": int(len(t)),
                "batch_held": int(ok.sum()),
                "batch_local": int(src.sum()),
                "batch_local_held": int((ok & src).sum()),
                "candidates": int(drawn),
                "propose_cpu_s": round(c1 - c0, 4),
                "sim_cpu_s": round(c2 - c1, 4),
                "observe_cpu_s": round(c3 - c2, 4),
                "step": round(sampler.step, 4),
            }
        )
        if progress is not None and progress(out):
            out.stop = "caller"
            break
    return out


__all__ = ["DEFAULT_EXPLORERS", "EPS_20", "OMEGA_PAPER", "AdaptiveRun", "AdaptiveSampler", "RhoSet", "run_adaptive"]
