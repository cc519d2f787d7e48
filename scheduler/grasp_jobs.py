"""Submitting grasp jobs (no Ray here): n diverse held grasps of a registered object, by the adaptive sampler.

A grasp job (:mod:`graspgrid.scoring.grasp_job`) is a ledger job of kind ``grasps`` that is
*sequential* (:data:`scheduler.ledger.SEQUENTIAL`): chunk k is batch k of the sampler, dispatched
only once chunks < k are committed (``workers/grasp_job_task.py`` rebuilds the sampler from their
files). It has :attr:`~graspgrid.scoring.grasp_job.GraspJobSpec.num_batches` chunks at most and
ends at the first batch whose manifest says ``final`` (n held, budget spent, max_sims, exhausted).
Its stored spec is :meth:`GraspJobSpec.to_dict() <graspgrid.scoring.grasp_job.GraspJobSpec.to_dict>`
with the simulation spec filled in (the gripper's, at the default density).

Bad input is refused before anything is queued (SpecError subclasses, HTTP 422 / exit 2):
n, budget_s or batch out of range or over the deployment's limits, an unknown object or gripper,
and an object with no feasible grasp for the gripper after a bounded search
(:func:`~graspgrid.scoring.grasp_job.check_feasible`, which names the candidates tried).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

from graspgrid.errors import SpecError
from graspgrid.grippers.builtins import is_builtin
from graspgrid.grippers.resolver import GripperResolver
from graspgrid.io.results_store import ResultsStore
from graspgrid.scoring.grasp_job import FEASIBLE_SEARCH, KIND, MAX_BUDGET_S, MAX_N, GraspJobSpec, check_feasible
from graspgrid.simulation.spec import SimulationSpec

from .jobs import IdempotencyConflictError, UnknownObjectError
from .ledger import Ledger
from .ledger_rows import JobRow


def submit_grasp_job(
    ledger: Ledger,
    store: ResultsStore,
    spec: GraspJobSpec,
    *,
    grippers: GripperResolver | None = None,
    idempotency_key: str | None = None,
    max_n: int = MAX_N,
    max_budget_s: float = MAX_BUDGET_S,
    max_active: int | None = None,
    search_limit: int = FEASIBLE_SEARCH,
    obj=None,
) -> tuple[JobRow, bool]:
    """Validate ``spec`` and enqueue it as a sequential ledger job; returns (job row, created).

    ``max_n`` / ``max_budget_s``: the deployment's limits on n and budget_s (SpecError naming the
    field). ``obj``: the object already loaded (the CLI's), else it is loaded from the store for the
    feasibility search. ``grippers``: where the gripper is found (default: the store's resolver).
    """
    from graspgrid.filtering import make_filter
    from graspgrid.io.object_store import load_stored_object

    if not isinstance(spec, GraspJobSpec):
        raise SpecError(f"a grasp job is submitted as a GraspJobSpec, got {type(spec).__name__}")
    if spec.n > max_n:
        raise SpecError(f"n must be in [1, {max_n:,}] held grasps (this deployment's limit), got {spec.n:,}")
    if spec.budget_s > max_budget_s:
        raise SpecError(f"budget_s must be in (0, {max_budget_s:g}] CPU-seconds (this deployment's limit), got {spec.budget_s:g}")
    if ledger.get_object(spec.object_id) is None:
        raise UnknownObjectError(f"unknown object {spec.object_id!r} (upload it first: POST /v1/objects)")
    grippers = grippers or store.grippers
    gripper = spec.gripper_description(grippers)  # SpecError naming an unknown gripper
    if not is_builtin(spec.gripper) and not spec.gripper_name:  # an uploaded gripper's id: its name goes with it (exports)
        spec = replace(spec, gripper_name=gripper.name)
    if obj is None:
        obj = load_stored_object(store, spec.object_id)
    if not spec.simulation:
        sim = SimulationSpec(gripper=spec.gripper, gripper_hash=spec.gripper_hash, density=float(obj.mass_properties.density))
        spec = replace(spec, simulation=sim.to_dict())
    else:
        sim = SimulationSpec.from_dict(spec.simulation)
        if sim.gripper_hash != spec.gripper_hash:
            raise SpecError(f"simulation: its gripper ({sim.gripper}) is not the job's ({spec.gripper})")
        spec = replace(spec, simulation=sim.to_dict())
    check_feasible(obj, gripper, make_filter(obj, gripper, poses="scattered"), seed=spec.seed, limit=search_limit)
    stored = spec.to_dict()
    request_hash = hashlib.sha256(json.dumps(stored, sort_keys=True).encode()).hexdigest()
    job, created = ledger.create_job(
        object_id=spec.object_id,
        spec=stored,
        grid_hash=spec.content_hash()[:16],
        num_chunks=spec.num_batches,
        total_poses=spec.max_sims,
        idempotency_key=idempotency_key,
        request_hash=request_hash,
        kind=KIND,
        sequential=True,
        max_active=max_active,
    )
    if not created and job.request_hash != request_hash:
        raise IdempotencyConflictError("this Idempotency-Key was already used for a different request")
    return job, created


def grasp_job_progress(ledger: Ledger, job: JobRow) -> dict:
    """Held so far, simulations, candidates, CPU-seconds, batches, the stop reason and the result summary of a grasp job."""
    committed = ledger.committed(job.job_id)
    spec = GraspJobSpec.from_dict(job.spec)
    final = next((m for m in committed if m.get("final")), None)
    cpu = sum(float(m.get("cpu_seconds", 0.0)) for m in committed)
    return {
        "n": spec.n,
        "budget_s": spec.budget_s,
        "batch": spec.batch,
        "held": job.sim_succeeded,
        "simulated": job.simulated,
        "candidates": sum(int(m.get("candidates", 0)) for m in committed),
        "batches": job.chunks_done,
        "max_batches": spec.num_batches,
        "cpu_seconds": round(cpu, 3),
        "held_per_cpu_s": round(job.sim_succeeded / cpu, 3) if cpu > 0 else None,
        "stop": final.get("stop") if final else None,
        "result": final.get("result") if final else None,
    }
