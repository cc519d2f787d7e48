"""Registering objects and planning jobs into chunks (no Ray here).

A grid job is a :class:`graspgrid.job_spec.GridJobSpec`, built once at the edge (a route, the
CLI, a benchmark); the ledger stores its :meth:`~graspgrid.job_spec.GridJobSpec.to_dict`
(``{"object_id", "grid", "simulation", "include_rejected"}``) and the dispatcher hands the typed
spec whole to the worker.

Planning counts poses and chunks (``total`` and ``num_chunks``). Limits come first: the
arithmetic bounds of :func:`graspgrid.geometry.grid.pose_count_bounds` refuse a grid whose *lower*
bound is over the pose limit before any orientation is generated, so an absurd request
costs microseconds; only a grid that may fit is built as a :class:`graspgrid.geometry.grid.GridPlan`
to count it exactly. Chunk k is the id range
``[k * chunk_size, min((k + 1) * chunk_size, total))`` and each worker decodes its
own poses, so nothing per chunk is materialised here.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridPlan, GridSpec, pose_count_bounds
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.mesh import GraspObject

from .ledger import Ledger
from .ledger_rows import JobRow

MAX_JOB_POSES = 10**12  # a billion-grasp job is fine; a trillion is a typo


class UnknownObjectError(SpecError):
    """The job names an object id that was never uploaded."""


class IdempotencyConflictError(SpecError):
    """An Idempotency-Key was reused with a different request body."""


class JobTooLargeError(SpecError):
    """The job's grid has more poses than the limit it was submitted under."""

    def __init__(self, poses: int, limit: int, *, at_least: bool = False):
        at = "at least " if at_least else ""
        super().__init__(f"the grid has {at}{poses:,} poses, more than this service's limit of {limit:,}")
        self.poses, self.limit = poses, limit


class ConfirmationRequiredError(SpecError):
    """The job's grid is over the size that needs an explicit ``confirm``."""

    def __init__(self, poses: int, threshold: int):
        super().__init__(
            f"the grid has {poses:,} poses, more than {threshold:,} (GRASPGRID_CONFIRM_POSES): a job this large runs "
            'for hours; resubmit with "confirm": true to start it, or use a coarser step or a lower so3_level '
            "(POST /v1/plans tells a grid's size without starting anything)"
        )
        self.poses, self.threshold = poses, threshold


class CostConfirmationRequiredError(ConfirmationRequiredError):
    """The planner estimated the job at more CPU-hours than the size that needs an explicit ``confirm``."""

    def __init__(self, poses: int, threshold: int, cpu_hours: float, cpu_hours_threshold: float):
        SpecError.__init__(
            self,
            f"the planner estimated this job at {cpu_hours:,.3g} CPU-hours, more than {cpu_hours_threshold:,g} "
            '(GRASPGRID_CONFIRM_CPU_HOURS): resubmit with "confirm": true to start it, or use a coarser step or a lower so3_level',
        )
        self.poses, self.threshold = poses, threshold
        self.cpu_hours, self.cpu_hours_threshold = cpu_hours, cpu_hours_threshold


def grid_size(bounds, grid: GridSpec, max_poses: int = MAX_JOB_POSES, grippers: GripperResolver = BUILTIN_GRIPPERS) -> tuple[int, int]:
    """(poses, chunks) of ``grid`` on an object with AABB ``bounds`` (2,3) [m]; JobTooLargeError over ``max_poses``.

    A grid whose arithmetic lower bound is over the limit is refused before any plan array exists.
    ``grippers`` finds the grid's gripper (an uploaded one is in the results store).
    """
    gripper = grid.gripper_description(grippers)
    lower, _ = pose_count_bounds(bounds, grid, gripper)
    if lower > max_poses:
        raise JobTooLargeError(lower, max_poses, at_least=True)
    plan = GridPlan.build(bounds, grid, gripper)
    if plan.total > max_poses:
        raise JobTooLargeError(plan.total, max_poses)
    return plan.total, plan.num_chunks


def register_object(ledger: Ledger, store: ResultsStore, obj: GraspObject) -> dict:
    """Save ``obj``'s processed geometry in the store (workers load it by id) and record it; idempotent."""
    store.put_object(obj.object_id, obj.to_ply_bytes(), name=obj.name)  # the name too: exports' object_name
    return ledger.add_object(obj.object_id, obj.name, obj.bounds.tolist(), float(obj.mass_properties.volume), bool(obj.repaired))


def submit_job(
    ledger: Ledger,
    spec: GridJobSpec,
    *,
    idempotency_key: str | None = None,
    max_poses: int = MAX_JOB_POSES,
    max_active: int | None = None,
    confirm_poses: int | None = None,
    confirmed: bool = False,
    grippers: GripperResolver = BUILTIN_GRIPPERS,
    chunk_subset: Sequence[int] | None = None,
) -> tuple[JobRow, bool]:
    """Plan and enqueue the job ``spec`` (built once at the edge, stored as :meth:`GridJobSpec.to_dict`); (job row, created).
    ``grippers`` finds the grid's gripper for planning (an uploaded one: the results store's resolver).
    ``chunk_subset``: run only these chunk numbers of the grid (a sampled job, e.g. ``bench/projection.py``);
    the stored spec and its hashes are the full job's, the job row's ``num_chunks`` / ``total_poses`` are the
    subset's, and an Idempotency-Key is checked against the spec and the subset together. SpecError naming
    ``chunk_subset`` for an empty list, a repeated number or one outside the grid's chunks.

    Raises SpecError subclasses on bad input (:class:`UnknownObjectError`; :class:`JobTooLargeError` over
    ``max_poses``; :class:`ConfirmationRequiredError` over ``confirm_poses`` unless ``confirmed``) and
    :class:`~scheduler.ledger.ActiveJobLimitError` while ``max_active`` jobs are queued or running.
    """
    if not isinstance(spec, GridJobSpec):
        raise SpecError(f"submit_job takes a GridJobSpec, got {type(spec).__name__}")
    meta = ledger.get_object(spec.object_id)
    if meta is None:
        raise UnknownObjectError(f"unknown object id {spec.object_id!r}: upload the mesh first (POST /v1/objects)")
    stored = spec.to_dict()
    request_hash = spec.request_hash()
    if chunk_subset is not None:
        chunk_subset = _checked_subset(chunk_subset)
        request_hash = hashlib.sha256(f"{request_hash}:chunks={','.join(map(str, chunk_subset))}".encode()).hexdigest()
    if idempotency_key is not None:
        # fast path without planning; create_job re-checks inside its transaction
        for j in ledger.list_jobs_by_key(idempotency_key):
            return _same_request(j, request_hash), False
    total, num_chunks = grid_size(meta["bounds"], spec.grid, max_poses, grippers)
    if chunk_subset is not None:
        total, num_chunks = _subset_size(chunk_subset, total, num_chunks, spec.grid.chunk_size)
    if confirm_poses is not None and total > confirm_poses and not confirmed:
        raise ConfirmationRequiredError(total, confirm_poses)
    job, created = ledger.create_job(
        object_id=spec.object_id,
        spec=stored,
        grid_hash=spec.grid.content_hash(),
        num_chunks=num_chunks,
        total_poses=total,
        idempotency_key=idempotency_key,
        request_hash=request_hash,
        max_active=max_active,
        chunks=chunk_subset,
    )
    return (job if created else _same_request(job, request_hash)), created


def _checked_subset(chunk_subset: Sequence[int]) -> list[int]:
    """The subset sorted; SpecError naming ``chunk_subset`` for an empty list, a non-integer or a repeat."""
    ks = list(chunk_subset)
    if not ks or any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) for k in ks):
        raise SpecError(f"chunk_subset must be a non-empty list of chunk numbers, got {ks[:5]!r}")
    out = sorted(int(k) for k in ks)
    if len(set(out)) != len(out):
        raise SpecError("chunk_subset lists a chunk number more than once")
    return out


def _subset_size(ks: list[int], total: int, num_chunks: int, chunk_size: int) -> tuple[int, int]:
    """(poses, chunks) of the chunks ``ks`` (sorted) of a grid of ``total`` poses in ``num_chunks`` chunks."""
    if ks[0] < 0 or ks[-1] >= num_chunks:
        raise SpecError(f"chunk_subset must hold chunk numbers in [0, {num_chunks}), got {ks[0] if ks[0] < 0 else ks[-1]}")
    poses = sum(min((k + 1) * chunk_size, total) - k * chunk_size for k in ks)  # chunk k: GridPlan.chunk_range(k)
    return poses, len(ks)


def _same_request(job: JobRow, request_hash: str) -> JobRow:
    if job.request_hash != request_hash:
        raise IdempotencyConflictError("this Idempotency-Key was already used for a different job request")
    return job
