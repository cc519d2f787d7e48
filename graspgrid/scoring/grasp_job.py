"""A *grasp job*: up to ``n`` diverse held grasps of one object, found by the adaptive sampler batch by batch.

The product of issue 23 ("grasps for my object in minutes"). The job runs
:class:`~graspgrid.samplers.adaptive.AdaptiveSampler` in batches of ``batch`` poses: batch k is
proposed from the labels of batches 0 … k−1, then simulated in MuJoCo. The batches are therefore
*sequential*; the distributed job (``scheduler/grasp_jobs.py``, ``workers/grasp_job_task.py``) runs
one chunk per batch and dispatches chunk k only once chunk k−1 is committed. This module is the
pure part both the worker and the CLI share:

* :class:`GraspJobSpec` — what is asked (object, gripper, n, budget, batch, seed, simulation
  spec, the sampler's parameters), validated, stored as :meth:`GraspJobSpec.to_dict`;
* :func:`replay` — rebuilds the sampler's state after batches 0 … k−1 from their stored poses and
  labels: each batch is proposed again (the sampler's random streams advance exactly as the first
  time) and checked to be the stored one bit for bit, then its stored labels are observed. So a
  worker that never saw the job (another process, a restarted controller) continues it exactly,
  and batch k run twice gives the same poses, labels and file;
* :func:`run_batch` — propose, simulate and observe batch k;
* :func:`stop_reason` — the stop rule after batch k: ``held`` (n held grasps), ``budget`` (the
  job's CPU-seconds reached ``budget_s``), ``sims`` (``max_sims`` simulations) or ``exhausted`` (the
  screens leave nothing to simulate);
* :func:`select_diverse` — the result: up to n of the held grasps by farthest-point sampling under
  ρ (:func:`graspgrid.scoring.selection.farthest_point_sampling`, starting at the first held one);
* :func:`check_feasible` — the submit-time bounded search for one feasible pose
  (:class:`NoFeasibleGraspError`, naming how many candidates were tried).

**Budget** ``budget_s`` is **CPU-seconds** (process time of the workers that ran the batches:
state replay, proposing = sampling + filtering + the sampler's kNN model, simulation, observing),
summed over the committed batches. CPU-seconds, not wall seconds, because that is the issue's
honest-cost measure, it does not depend on how busy the machine is, and it survives a controller
restart (each batch's CPU-seconds are in its committed manifest). The budget is checked after
each batch, so a job overshoots it by at most one batch. Which batch the budget stops at depends
on timings and is not reproducible; with a budget that is not reached (stop ``held`` / ``sims``)
the job's grasps are a function of (object, gripper, seed, batch, n, parameters) only.

Units: positions [m], quaternions (w, x, y, z) of the ACRONYM hand frame in the object frame,
ρ [rad], ω [rad/m], budget [CPU-s].
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from graspgrid import validate
from graspgrid.errors import DeterministicError, SpecError
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver, gripper_ref_hash
from graspgrid.samplers.adaptive import DEFAULT_EXPLORERS, OMEGA_PAPER, AdaptiveSampler

if TYPE_CHECKING:
    from graspgrid.filtering.exact import Classifier
    from graspgrid.grippers.description import GripperDescription
    from graspgrid.objects.mesh import GraspObject

KIND = "grasps"
VERSION = 1
MAX_N = 100_000  # farthest-point selection is O(n · held)
MAX_BATCH = 4096
MAX_BUDGET_S = 7 * 24 * 3600.0  # the spec's own bound; a deployment's limit is lower (GRASPGRID_MAX_GRASP_BUDGET_S)
MAX_SIMS = 10_000_000
SIMS_PER_HELD = 50  # default max_sims = 50 n: even a 4 % held rate reaches n
DEFAULT_BATCH = 256
FEASIBLE_SEARCH = 5_000  # candidates per explorer of the submit-time search for a feasible pose (GRASPGRID_GRASP_SEARCH)
MAX_ATTEMPTS = 200_000  # explorer candidates per batch before the batch gives up


class NoFeasibleGraspError(SpecError):
    """The bounded search found no feasible (collision-free, non-empty) grasp of the object for the gripper."""


class ReplayMismatchError(DeterministicError):
    """A stored batch is not what the sampler proposes again: the batches were written by another version."""


@dataclass(frozen=True)
class GraspJobSpec:
    """What a grasp job asks for; see the module docstring.

    object_id : the stored object's id. gripper / gripper_hash / gripper_name : as in
    :class:`~graspgrid.geometry.grid.GridSpec` (a built-in name or an uploaded gripper's id).
    n : held grasps wanted (1 … MAX_N). budget_s : CPU-seconds (> 0). batch : poses per batch (= chunk).
    seed : the sampler's seed. max_sims : simulations at most (default SIMS_PER_HELD · n).
    simulation : the :class:`~graspgrid.simulation.spec.SimulationSpec` dict labelling the poses.
    params : :class:`~graspgrid.samplers.adaptive.AdaptiveSampler` keyword parameters ({} = its defaults).
    """

    object_id: str
    n: int
    budget_s: float
    gripper: str = DEFAULT_GRIPPER
    batch: int = DEFAULT_BATCH
    seed: int = 0
    max_sims: int = 0
    simulation: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    gripper_hash: str = ""
    gripper_name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.object_id, str) or not self.object_id:
            raise SpecError(f"object_id must be a non-empty string, got {self.object_id!r}")
        validate.integer("n", self.n, 1, MAX_N, plain=True)
        object.__setattr__(self, "budget_s", validate.number("budget_s", self.budget_s, 0.0, MAX_BUDGET_S, plain=True, unit="CPU-s"))
        if not self.budget_s > 0:
            raise SpecError(f"budget_s must be > 0 CPU-seconds, got {self.budget_s!r}")
        validate.integer("batch", self.batch, 1, MAX_BATCH, plain=True)
        validate.integer("seed", self.seed, 0, 2**63 - 1, plain=True)
        if self.max_sims in (0, None):
            object.__setattr__(self, "max_sims", min(MAX_SIMS, SIMS_PER_HELD * int(self.n)))
        validate.integer("max_sims", self.max_sims, 1, MAX_SIMS, plain=True)
        if not isinstance(self.params, dict) or not isinstance(self.simulation, dict):
            raise SpecError("params and simulation must be JSON objects")
        bad = sorted(set(self.params) - set(AdaptiveSampler.PARAMS))
        if bad:
            raise SpecError(f"params: unknown adaptive-sampler parameters {bad} (known: {list(AdaptiveSampler.PARAMS)})")
        if not isinstance(self.gripper, str):
            raise SpecError(f"gripper must be a name, got {self.gripper!r}")
        object.__setattr__(self, "gripper_hash", gripper_ref_hash(self.gripper, self.gripper_hash))

    # ------------------------------------------------------------------ derived

    @property
    def num_batches(self) -> int:
        """Batches at most (the ledger's chunk count): ⌈max_sims / batch⌉."""
        return math.ceil(self.max_sims / self.batch)

    def batch_size(self, k: int) -> int:
        """Poses asked of batch k (the last one cut to max_sims)."""
        return max(0, min(self.batch, self.max_sims - int(k) * self.batch))

    @property
    def omega(self) -> float:
        return float(self.params.get("omega", OMEGA_PAPER))

    def gripper_description(self, grippers: GripperResolver = BUILTIN_GRIPPERS) -> GripperDescription:
        return grippers.resolve(self.gripper, self.gripper_hash)

    def grid_spec(self) -> dict:
        """A GridSpec dict naming only the gripper (the exports' record of it; the job has no grid)."""
        from graspgrid.geometry.grid import GridSpec

        return GridSpec(gripper=self.gripper, gripper_hash=self.gripper_hash, gripper_name=self.gripper_name).to_dict()

    # ------------------------------------------------------------------ (de)serialisation

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"kind": KIND, "version": VERSION}
        for f in fields(self):
            d[f.name] = getattr(self, f.name)
        d["params"], d["simulation"] = dict(self.params), dict(self.simulation)
        return d

    @classmethod
    def from_dict(cls, d: dict | GraspJobSpec) -> GraspJobSpec:
        if isinstance(d, GraspJobSpec):
            return d
        if not isinstance(d, dict) or d.get("kind") != KIND or d.get("version") != VERSION:
            raise SpecError(f"not a version-{VERSION} grasp job spec: {str(d)[:200]}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known - {"kind", "version"})
        if unknown:
            raise SpecError(f"grasp job spec: unknown fields {unknown}")
        return cls(**{k: v for k, v in d.items() if k in known})

    def content_hash(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


# ---------------------------------------------------------------------- the sampler's life


def new_sampler(obj: GraspObject, gripper: GripperDescription, spec: GraspJobSpec) -> AdaptiveSampler:
    """The job's sampler before any batch: seeded by ``spec.seed``, the spec's parameters."""
    return AdaptiveSampler(obj, gripper, np.random.default_rng(spec.seed), **spec.params)


@dataclass
class Batch:
    """One batch: positions (m,3) [m], quats (m,4), success (m,) bool, local (m,) bool (from a local move),
    candidates drawn for it, the simulation columns of the chunk schema (None when m = 0), its CPU-seconds."""

    positions: np.ndarray
    quats: np.ndarray
    success: np.ndarray
    local: np.ndarray
    candidates: int
    sim_columns: dict | None
    cpu_s: float = 0.0


def replay(
    sampler: AdaptiveSampler, feasibility: Classifier, spec: GraspJobSpec, batches: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> None:
    """Bring a fresh sampler to its state after ``batches`` [(positions, quats, success) of batch 0, 1, …].

    :class:`ReplayMismatchError` when a re-proposed batch differs from the stored one.
    """
    for k, (t, q, ok) in enumerate(batches):
        pt, pq, _ = sampler.propose(feasibility, spec.batch_size(k), max_attempts=MAX_ATTEMPTS)
        if pt.shape != np.shape(t) or not (np.array_equal(pt, t) and np.array_equal(pq, q)):
            raise ReplayMismatchError(
                f"batch {k}: the sampler proposes {len(pt)} poses that differ from the {len(t)} stored ones "
                "(written by another version of the sampler?)"
            )
        sampler.observe(np.asarray(t), np.asarray(q), np.asarray(ok, bool))


def run_batch(sampler: AdaptiveSampler, feasibility: Classifier, simulator, spec: GraspJobSpec, k: int) -> Batch:
    """Propose batch k, simulate it with ``simulator`` (a GraspSimulator), observe its labels.

    Batch 0 without a feasible pose raises :class:`NoFeasibleGraspError`; a later batch whose
    explorers find none (or whose screens leave none) comes back empty (stop ``exhausted``).
    """
    from graspgrid.geometry.transforms import poses_to_matrices

    c0 = time.process_time()
    try:
        t, q, drawn = sampler.propose(feasibility, spec.batch_size(k), max_attempts=MAX_ATTEMPTS)
    except SpecError as e:
        if k == 0:
            raise NoFeasibleGraspError(f"no feasible grasp for this object and gripper: {e}") from None
        t, q, drawn = np.zeros((0, 3)), np.zeros((0, 4)), 0
    src = sampler._pending.copy() if sampler._pending is not None else np.zeros(len(t), bool)
    if not len(t):
        return Batch(t, q, np.zeros(0, bool), np.zeros(0, bool), int(drawn), None, time.process_time() - c0)
    res = simulator.simulate(poses_to_matrices(t, q))
    ok = np.asarray(res.object_in_gripper, bool)
    sampler.observe(t, q, ok)
    return Batch(t, q, ok, np.asarray(src, bool), int(drawn), res.columns(), time.process_time() - c0)


def stop_reason(spec: GraspJobSpec, k: int, held: int, cpu_s: float, batch_sims: int) -> str | None:
    """Why the job stops after batch k (held grasps and CPU-seconds so far, batch k included), or None."""
    if held >= spec.n:
        return "held"
    if batch_sims == 0:
        return "exhausted"
    if cpu_s >= spec.budget_s:
        return "budget"
    if k + 1 >= spec.num_batches:
        return "sims"
    return None


def select_diverse(t: np.ndarray, q: np.ndarray, success: np.ndarray, n: int, *, omega: float = OMEGA_PAPER) -> np.ndarray:
    """Rows of up to ``n`` held poses, in farthest-point order under ρ (first: the first held row). Deterministic."""
    from graspgrid.scoring.selection import farthest_point_sampling

    held = np.flatnonzero(np.asarray(success, bool))
    if not len(held):
        return held
    picks, _ = farthest_point_sampling(np.asarray(t)[held], np.asarray(q)[held], int(n), 0, omega=omega)
    return held[picks]


def check_feasible(
    obj: GraspObject, gripper: GripperDescription, feasibility: Classifier, *, seed: int = 0, limit: int = FEASIBLE_SEARCH
) -> int:
    """Candidates drawn until each of the sampler's explorers found a feasible pose (it needs every one of them).

    :class:`NoFeasibleGraspError` naming the explorer and the candidates tried when one finds none in ``limit``.
    """
    from graspgrid.samplers import CONFIGURATIONS, draw_feasible, make_sampler

    tried = 0
    for label in DEFAULT_EXPLORERS:
        sampler, p = CONFIGURATIONS[label]
        s = make_sampler(sampler, obj, gripper, seed=np.random.SeedSequence([seed, 0]), params=p)
        try:
            tried += int(draw_feasible(s, feasibility, 1, max_attempts=limit).attempts)
        except SpecError:
            raise NoFeasibleGraspError(
                f"object {obj.name!r}: no feasible grasp for gripper {gripper.name!r} after {tried + limit:,} candidates "
                f"({limit:,} from {label}, which found none; the adaptive sampler explores with {', '.join(DEFAULT_EXPLORERS)}): "
                "the object may be too large for the gripper's opening"
            ) from None
    return tried


__all__ = [
    "KIND",
    "MAX_BATCH",
    "MAX_BUDGET_S",
    "MAX_N",
    "Batch",
    "GraspJobSpec",
    "NoFeasibleGraspError",
    "ReplayMismatchError",
    "check_feasible",
    "new_sampler",
    "replay",
    "run_batch",
    "select_diverse",
    "stop_reason",
]
