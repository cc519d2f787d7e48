"""Planning sampler-evaluation jobs (no Ray here).

An evaluation runs the sampler of an :class:`~graspgrid.scoring.evaluation_spec.EvaluationSpec`
up to its budget of ``n`` feasible samples for the object of a *finished* grid job (the
dense reference), in chunks of ``chunk_samples`` on the same workers, simulates them with
the reference's simulation spec (unless the spec says not to), and scores them against
the reference's successful grasps. In the ledger it is a job of kind ``evaluation``,
*gated*: chunks 0 … num_sample_chunks−1 draw samples; the last chunk (number
``num_sample_chunks``) computes the curves and runs only once all sample chunks are
committed. Its stored spec is :meth:`EvaluationJobSpec.to_dict()
<graspgrid.scoring.evaluation_spec.EvaluationJobSpec.to_dict>`::

    {"kind": "evaluation", "version": 2, "object_id", "reference_job_id", "grid": the reference's GridSpec dict,
     "simulation": the reference's SimulationSpec dict | None, "evaluation": EvaluationSpec dict (canonical params,
     simulate and eps resolved)}

Chunk k's samples come from random stream (seed, k) (:mod:`graspgrid.scoring.evaluation`),
so the job's results do not depend on scheduling, retries or the number of workers.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

from graspgrid.errors import RetryableError, SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.grippers.resolver import GripperResolver
from graspgrid.io.results_store import ResultsStore
from graspgrid.scoring.evaluation_spec import MAX_SAMPLES, EvaluationJobSpec, EvaluationSpec
from graspgrid.simulation.spec import build_sim_spec

from .jobs import IdempotencyConflictError, UnknownObjectError
from .ledger import Ledger
from .ledger_rows import JobRow


class UnknownJobError(SpecError):
    """The request names a job id that is not in the ledger (HTTP 404)."""


class ReferenceNotReadyError(RetryableError):
    """The reference job has not finished yet (HTTP 409; submitting again once it has will work)."""


def bind_to_reference(reference: JobRow, spec: EvaluationSpec) -> EvaluationJobSpec:
    """The job spec of ``spec`` against a succeeded grid job's ledger row; ``simulate`` None -> as the reference.

    ``eps`` None -> 1x and 2x the reference grid's resolution (:meth:`EvaluationSpec.with_reference_eps`),
    so the stored spec names its radii.

    SpecError when the spec asks to simulate a reference that was not simulated, or names
    another gripper than the reference's grid.
    """
    ref_spec = reference.spec
    simulation = build_sim_spec(ref_spec.get("simulation"))
    simulate = simulation is not None if spec.simulate is None else spec.simulate
    grid = GridSpec.from_dict(ref_spec["grid"])
    return EvaluationJobSpec(
        evaluation=replace(spec.with_reference_eps(grid), simulate=simulate),
        object_id=reference.object_id,
        reference_job_id=reference.job_id,
        grid=grid,
        simulation=simulation if simulate else None,
    )


def submit_evaluation(
    ledger: Ledger,
    store: ResultsStore,
    reference_job_id: str,
    spec: EvaluationSpec,
    *,
    idempotency_key: str | None = None,
    max_samples: int = MAX_SAMPLES,
    max_active: int | None = None,
) -> tuple[JobRow, bool]:
    """Validate ``spec`` against the reference job and enqueue it; returns (ledger row, created).

    The sampler's parameters are made canonical on the stored object (ranges checked).
    ``max_samples`` is the deployment's cap on ``spec.n``. Raises SpecError subclasses, and
    :class:`~scheduler.ledger.ActiveJobLimitError` while ``max_active`` jobs (grid jobs and evaluations)
    are queued or running: checked in the insert's transaction, as for grid jobs.
    """
    from graspgrid.io.object_store import load_stored_object

    if not isinstance(spec, EvaluationSpec):
        raise SpecError(f"an evaluation is submitted as an EvaluationSpec, got {type(spec).__name__}")
    ref = ledger.get_job(reference_job_id)
    if ref is None or ref.kind != "grid":
        raise UnknownJobError(f"unknown reference job {reference_job_id!r} (a grid job id from POST /v1/jobs)")
    if ref.state in ("queued", "running"):
        raise ReferenceNotReadyError(
            f"reference job {reference_job_id} is still {ref.state}: {ref.chunks_done}/{ref.num_chunks} chunks done"
        )
    if ref.state != "succeeded":
        raise SpecError(f"reference job {reference_job_id} ended {ref.state}; an evaluation needs a succeeded one")
    if ref.manifest_at is None:
        raise ReferenceNotReadyError(f"reference job {reference_job_id}'s manifest is not written yet")
    if ledger.get_object(ref.object_id) is None:
        raise UnknownObjectError(f"object {ref.object_id} of the reference job is not registered")
    cap = min(max_samples, MAX_SAMPLES)
    if spec.n > cap:
        raise SpecError(f"n (feasible samples) must be in [1, {cap:,}], got {spec.n}")
    grippers = GripperResolver(store=store)  # the spec's gripper: a built-in or one uploaded to this store
    spec.gripper_description(grippers)  # SpecError for an unknown gripper, before the reference is compared
    job_spec = bind_to_reference(ref, spec)  # gripper and simulation checks before loading the object
    canonical = job_spec.evaluation.with_canonical_params(load_stored_object(store, ref.object_id), grippers)
    stored = replace(job_spec, evaluation=canonical).to_dict()
    request_hash = hashlib.sha256(json.dumps(stored, sort_keys=True).encode()).hexdigest()
    job, created = ledger.create_job(
        object_id=ref.object_id,
        spec=stored,
        grid_hash=ref.grid_hash,
        num_chunks=canonical.num_sample_chunks + 1,
        total_poses=canonical.n,
        idempotency_key=idempotency_key,
        request_hash=request_hash,
        kind="evaluation",
        gated=True,
        max_active=max_active,
    )
    if not created and job.request_hash != request_hash:
        raise IdempotencyConflictError("this Idempotency-Key was already used for a different request")
    return job, created
