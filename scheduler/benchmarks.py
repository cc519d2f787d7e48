"""Planning benchmark jobs: a stored grasp set scored against a finished reference job (no Ray here).

A benchmark (:mod:`graspgrid.scoring.benchmark_spec`) is a *gated* ledger job of kind ``benchmark``:
chunks 0 … num_grasp_chunks−1 check (and simulate) their slice of the grasp set, the last chunk scores
them all once every other chunk is committed (as an evaluation's final chunk). Its stored spec is
:meth:`BenchmarkJobSpec.to_dict() <graspgrid.scoring.benchmark_spec.BenchmarkJobSpec.to_dict>` with the
reference's grid and simulation spec, ε and the robust set resolved. Chunk k's result depends only on the
set, the reference's object, gripper and simulation spec: scheduling and retries change nothing.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.grasp_set_store import grasp_set_meta
from graspgrid.io.results_store import ResultsStore
from graspgrid.scoring.benchmark_spec import BenchmarkJobSpec, BenchmarkSpec
from graspgrid.simulation.spec import build_sim_spec

from .evaluations import ReferenceNotReadyError, UnknownJobError
from .jobs import IdempotencyConflictError, UnknownObjectError
from .ledger import Ledger
from .ledger_rows import JobRow

REQUEST_FIELDS = ("chunk_samples", "eps", "robust", "missed_k", "checkpoints", "omega")


class UnknownGraspSetError(UnknownJobError):
    """The request names a grasp set that is not stored (HTTP 404)."""


def finished_reference(ledger: Ledger, reference_job_id: str) -> JobRow:
    """The ledger row of a succeeded grid job with its manifest written; typed errors otherwise (404 / 409 / 422)."""
    ref = ledger.get_job(reference_job_id)
    if ref is None or ref.kind != "grid":
        raise UnknownJobError(f"unknown reference job {reference_job_id!r} (a grid job id from POST /v1/jobs)")
    if ref.state in ("queued", "running"):
        raise ReferenceNotReadyError(
            f"reference job {reference_job_id} is still {ref.state}: {ref.chunks_done}/{ref.num_chunks} chunks done"
        )
    if ref.state != "succeeded":
        raise SpecError(f"reference job {reference_job_id} ended {ref.state}; a benchmark needs a succeeded one")
    if ref.manifest_at is None:
        raise ReferenceNotReadyError(f"reference job {reference_job_id}'s manifest is not written yet")
    if ledger.get_object(ref.object_id) is None:
        raise UnknownObjectError(f"object {ref.object_id} of the reference job is not registered")
    return ref


def benchmark_job_spec(ref: JobRow, meta: Mapping, request: Mapping | None = None) -> BenchmarkJobSpec:
    """The job spec of grasp set ``meta`` (its stored meta) against reference row ``ref``; SpecError naming the field.

    ``request`` : optional fields of :data:`REQUEST_FIELDS` (None = derived from the reference).
    """
    request = dict(request or {})
    unknown = sorted(set(request) - set(REQUEST_FIELDS))
    if unknown:
        raise SpecError(f"unknown benchmark fields: {unknown}; known: {list(REQUEST_FIELDS)}")
    grid = GridSpec.from_dict(ref.spec["grid"])
    if meta["gripper"] != grid.gripper or meta["gripper_hash"] != grid.gripper_hash:
        raise SpecError(
            f"gripper: grasp set {meta['id']} was converted for gripper {meta['gripper']!r}, but reference job {ref.job_id} "
            f"was computed with {grid.gripper!r}: upload the set again with gripper={grid.gripper}"
        )
    spec = BenchmarkSpec(
        grasp_set=meta["id"],
        grasps=meta["grasps"],
        has_scores=bool(meta["has_scores"]),
        gripper=meta["gripper"],
        gripper_hash=meta["gripper_hash"],
        name=meta.get("name", ""),
        **{k: v for k, v in request.items() if v is not None},
    )
    return BenchmarkJobSpec(
        benchmark=spec.with_reference_eps(grid),
        object_id=ref.object_id,
        reference_job_id=ref.job_id,
        grid=grid,
        simulation=build_sim_spec(ref.spec.get("simulation")),
    )


def submit_benchmark(
    ledger: Ledger,
    store: ResultsStore,
    reference_job_id: str,
    grasp_set: str,
    request: Mapping | None = None,
    *,
    idempotency_key: str | None = None,
    max_active: int | None = None,
) -> tuple[JobRow, bool]:
    """Validate and enqueue a benchmark of stored grasp set ``grasp_set`` against ``reference_job_id``; (row, created).

    Raises :class:`UnknownGraspSetError` / :class:`UnknownJobError` (404), ReferenceNotReadyError (409),
    SpecError (422: another gripper, a bad field), ActiveJobLimitError (429) like an evaluation.
    """
    if not isinstance(grasp_set, str) or not grasp_set:
        raise SpecError(f"grasp_set must be a grasp set id, got {grasp_set!r}")
    ref = finished_reference(ledger, reference_job_id)
    try:
        meta = grasp_set_meta(store, grasp_set)
    except SpecError:
        meta = None  # a malformed id names no stored set
    if meta is None:
        raise UnknownGraspSetError(f"unknown grasp set {grasp_set!r} (an id from POST /v1/grasp-sets)")
    job_spec = benchmark_job_spec(ref, meta, request)
    stored = job_spec.to_dict()
    request_hash = hashlib.sha256(json.dumps(stored, sort_keys=True).encode()).hexdigest()
    job, created = ledger.create_job(
        object_id=ref.object_id,
        spec=stored,
        grid_hash=ref.grid_hash,
        num_chunks=job_spec.num_grasp_chunks + 1,
        total_poses=job_spec.benchmark.grasps,
        idempotency_key=idempotency_key,
        request_hash=request_hash,
        kind="benchmark",
        gated=True,
        max_active=max_active,
    )
    if not created and job.request_hash != request_hash:
        raise IdempotencyConflictError("this Idempotency-Key was already used for a different request")
    return job, created
