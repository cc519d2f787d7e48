"""Planning sampler-evaluation jobs (no Ray here).

An evaluation runs sampler S with paper-named parameters up to a budget of ``n``
feasible samples for the object of a *finished* grid job (the dense reference), in
chunks of ``chunk_samples`` on the same workers, simulates them with the reference's
simulation spec (unless told not to), and scores them against the reference's
successful grasps. In the ledger it is a job of kind ``evaluation``, *gated*: chunks
0 … num_sample_chunks−1 draw samples; the last chunk (number ``num_sample_chunks``)
computes the curves and runs only once all sample chunks are committed. Its spec::

    {"kind": "evaluation", "object_id", "reference_job_id", "grid": the reference's GridSpec dict,
     "sampler", "params" (canonical, angles in rad, lengths in m), "seed", "n", "chunk_samples",
     "num_sample_chunks", "eps": [rad], "robust": {"eps": rad, "gamma"} | None, "missed_k",
     "checkpoints", "simulation": dict | None}

Chunk k's samples come from random stream (seed, k) (:mod:`graspgrid.evaluation`),
so the job's results do not depend on scheduling, retries or the number of workers.
"""

from __future__ import annotations

import hashlib
import json
import math

from graspgrid.errors import RetryableError, SpecError
from graspgrid.evaluation import DEFAULT_EPS
from scheduler.store import ResultsStore

from .jobs import IdempotencyConflictError, UnknownObjectError
from .ledger import Ledger

MAX_SAMPLES = 10_000_000
MAX_EPS = 16


class UnknownJobError(SpecError):
    """The request names a job id that is not in the ledger (HTTP 404)."""


class ReferenceNotReadyError(RetryableError):
    """The reference job has not finished yet (HTTP 409; submitting again once it has will work)."""


def evaluation_spec(reference: dict, *, sampler: str, params: dict, seed: int, n: int, chunk_samples: int,
                    eps: list[float], robust: dict | None, missed_k: int, checkpoints: int,
                    simulate: bool | None) -> dict:
    ref_spec = reference["spec"]
    simulation = ref_spec.get("simulation") if simulate is not False else None
    if simulate and simulation is None:
        raise SpecError(f"reference job {reference['job_id']} was not simulated, so there is no simulation spec to "
                        "label the samples with; submit with simulate=false (coverage of the feasible set)")
    return {
        "kind": "evaluation", "object_id": reference["object_id"], "reference_job_id": reference["job_id"],
        "grid": ref_spec["grid"], "sampler": sampler, "params": params, "seed": int(seed), "n": int(n),
        "chunk_samples": int(chunk_samples), "num_sample_chunks": math.ceil(n / chunk_samples),
        "eps": [float(e) for e in eps], "robust": robust, "missed_k": int(missed_k), "checkpoints": int(checkpoints),
        "simulation": simulation,
    }


def _canonical_params(store: ResultsStore, object_id: str, grid: dict, sampler: str, params: dict | None) -> dict:
    """Build the sampler once on the stored object: checks its name and parameters, returns them canonical."""
    from graspgrid.gripper import get_gripper
    from graspgrid.samplers import make_sampler
    from graspgrid.store import load_stored_object

    obj = load_stored_object(store, object_id)
    return make_sampler(sampler, obj, get_gripper(grid["gripper"]), seed=0, params=params).params


def submit_evaluation(
    ledger: Ledger, store: ResultsStore, reference_job_id: str, *, sampler: str, params: dict | None = None,
    n: int, chunk_samples: int = 1000, seed: int = 0, eps: list[float] = DEFAULT_EPS,
    robust: dict | None = None, missed_k: int = 20, checkpoints: int = 12, simulate: bool | None = None,
    idempotency_key: str | None = None, max_samples: int = MAX_SAMPLES,
) -> tuple[dict, bool]:
    """Validate and enqueue an evaluation; returns (ledger row, created). Raises SpecError subclasses."""
    ref = ledger.get_job(reference_job_id)
    if ref is None or ref.get("kind", "grid") != "grid":
        raise UnknownJobError(f"unknown reference job {reference_job_id!r} (a grid job id from POST /v1/jobs)")
    if ref["state"] in ("queued", "running"):
        raise ReferenceNotReadyError(f"reference job {reference_job_id} is still {ref['state']}: "
                                     f"{ref['chunks_done']}/{ref['num_chunks']} chunks done")
    if ref["state"] != "succeeded":
        raise SpecError(f"reference job {reference_job_id} ended {ref['state']}; an evaluation needs a succeeded one")
    if ref["manifest_at"] is None:
        raise ReferenceNotReadyError(f"reference job {reference_job_id}'s manifest is not written yet")
    if ledger.get_object(ref["object_id"]) is None:
        raise UnknownObjectError(f"object {ref['object_id']} of the reference job is not registered")
    if not 1 <= n <= min(max_samples, MAX_SAMPLES):
        raise SpecError(f"n (feasible samples) must be in [1, {min(max_samples, MAX_SAMPLES):,}], got {n}")
    if not 1 <= chunk_samples <= 1_000_000:
        raise SpecError(f"chunk_samples must be in [1, 1000000], got {chunk_samples}")
    eps = [float(e) for e in eps]
    if not eps or len(eps) > MAX_EPS or any(not (0 <= e < 10) for e in eps):
        raise SpecError(f"eps needs 1 to {MAX_EPS} radii in [0, 10) rad, got {eps}")
    if robust is not None:
        r_eps, gamma = float(robust.get("eps", -1)), float(robust.get("gamma", 0.5))
        if not (0 <= r_eps < 10 and 0 <= gamma <= 1):
            raise SpecError(f"robust needs eps in [0, 10) rad and gamma in [0, 1], got {robust}")
        robust = {"eps": r_eps, "gamma": gamma}
    if not 0 <= missed_k <= 10_000 or not 1 <= checkpoints <= 100:
        raise SpecError("missed_k must be in [0, 10000] and checkpoints in [1, 100]")
    canonical = _canonical_params(store, ref["object_id"], ref["spec"]["grid"], sampler, params)
    spec = evaluation_spec(ref, sampler=sampler, params=canonical, seed=seed, n=n, chunk_samples=chunk_samples,
                           eps=eps, robust=robust, missed_k=missed_k, checkpoints=checkpoints, simulate=simulate)
    request_hash = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()
    job, created = ledger.create_job(
        object_id=ref["object_id"], spec=spec, grid_hash=ref["grid_hash"], num_chunks=spec["num_sample_chunks"] + 1,
        total_poses=n, idempotency_key=idempotency_key, request_hash=request_hash, kind="evaluation", gated=True)
    if not created and job["request_hash"] != request_hash:
        raise IdempotencyConflictError("this Idempotency-Key was already used for a different request")
    return job, created
