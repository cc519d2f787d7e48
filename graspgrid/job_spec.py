"""The typed spec of a grid job, built once at the edge and passed whole to the worker.

A grid job is (object, grid, simulation, include_rejected). :class:`GridJobSpec` holds the
three typed parts — a :class:`~graspgrid.geometry.grid.GridSpec`, a
:class:`~graspgrid.simulation.spec.SimulationSpec` or None (filter only) — validated when it is
built, so a route, the CLI and the benchmarks share one constructor
(:meth:`GridJobSpec.from_request`) and the ledger stores :meth:`GridJobSpec.to_dict` once; the
dispatcher hands the object itself to the Ray task, which rebuilds nothing.

Stored form (unchanged from before this class existed, so stored jobs, their request hashes
and their grid and simulation hashes are the same)::

    {"object_id": str, "grid": GridSpec.to_dict(), "simulation": SimulationSpec.to_dict() | None,
     "include_rejected": bool}

An evaluation job's spec is :class:`~graspgrid.scoring.evaluation_spec.EvaluationJobSpec` (``"kind":
"evaluation"`` in its stored form); :func:`job_spec_from_dict` reads either.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import DEFAULT_CHUNK_SIZE, GridSpec
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver
from graspgrid.scoring.evaluation_spec import EvaluationJobSpec
from graspgrid.simulation.spec import SimulationSpec, build_sim_spec

OBJECT_ID_LENGTH = 16


@dataclass(frozen=True)
class GridJobSpec:
    """One grid job.

    object_id : the object's content hash (16 hex digits), as registered in the ledger and store.
    grid : step [m], SO(3) level, chunk size, gripper.
    simulation : how feasible poses are simulated (its gripper is the grid's); None: filter only.
    include_rejected : also write the collision / empty poses to the chunk files.
    """

    object_id: str
    grid: GridSpec
    simulation: SimulationSpec | None = None
    include_rejected: bool = False

    kind = "grid"

    def __post_init__(self) -> None:
        if not isinstance(self.object_id, str) or not self.object_id:
            raise SpecError(f"object_id must be a non-empty string, got {self.object_id!r}")
        if not isinstance(self.grid, GridSpec):
            raise SpecError(f"grid must be a GridSpec, got {type(self.grid).__name__}")
        if self.simulation is not None:
            if not isinstance(self.simulation, SimulationSpec):
                raise SpecError(f"simulation must be a SimulationSpec or None, got {type(self.simulation).__name__}")
            if self.simulation.gripper != self.grid.gripper:
                raise SpecError(
                    f"simulation.gripper: {self.simulation.gripper!r} is not the grid's gripper {self.grid.gripper!r}: leave it out"
                )
        if not isinstance(self.include_rejected, bool):
            raise SpecError(f"include_rejected must be true or false, got {self.include_rejected!r}")

    # --------------------------------------------------------------- building

    @classmethod
    def from_request(
        cls,
        object_id: str,
        *,
        step: float,
        so3_level: int,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        gripper: str | None = None,
        simulation: Mapping[str, Any] | SimulationSpec | None = None,
        include_rejected: bool = False,
        grippers: GripperResolver = BUILTIN_GRIPPERS,
    ) -> GridJobSpec:
        """The spec of a job as a request names it (REST body, CLI flags, a benchmark): SpecError naming the field.

        ``simulation`` is a mapping of :class:`SimulationSpec` fields (``{}``: the default spec), a
        spec, or None (filter only). Without ``gripper`` in it, the simulation uses the grid's gripper.
        ``grippers`` finds the gripper named (the edge's resolver: an uploaded gripper's name and hash
        are recorded in the spec, which looks nothing up afterwards).
        """
        grid = GridSpec.for_gripper(gripper or DEFAULT_GRIPPER, grippers, step=step, so3_level=so3_level, chunk_size=chunk_size)
        sim: SimulationSpec | None
        if simulation is None or isinstance(simulation, SimulationSpec):
            sim = simulation
        else:
            d = dict(simulation)
            d.setdefault("gripper", grid.gripper)
            if d["gripper"] != grid.gripper:
                raise SpecError(f"simulation.gripper: {d['gripper']!r} is not the grid's gripper {grid.gripper!r}: leave it out")
            sim = build_sim_spec(d)
        return cls(object_id=object_id, grid=grid, simulation=sim, include_rejected=bool(include_rejected))

    # --------------------------------------------------------------- identity

    def to_dict(self) -> dict:
        """The stored form (module docstring)."""
        return {
            "object_id": self.object_id,
            "grid": self.grid.to_dict(),
            "simulation": None if self.simulation is None else self.simulation.to_dict(),
            "include_rejected": self.include_rejected,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | GridJobSpec) -> GridJobSpec:
        """A stored grid job spec -> GridJobSpec (SpecError if it is not one this version can read)."""
        if isinstance(d, GridJobSpec):
            return d
        if not isinstance(d, Mapping) or d.get("kind", "grid") != "grid":
            raise SpecError("not a grid job spec")
        try:
            return cls(
                object_id=d["object_id"],
                grid=GridSpec.from_dict(d["grid"]),
                simulation=build_sim_spec(d.get("simulation")),
                include_rejected=bool(d.get("include_rejected", False)),
            )
        except KeyError as e:
            raise SpecError(f"grid job spec: missing field {e.args[0]!r}") from None

    def request_hash(self) -> str:
        """sha256 of the stored form (what an Idempotency-Key is checked against)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    def simulation_hash(self) -> str:
        """The simulation spec's content hash, "none" when filtering only."""
        return "none" if self.simulation is None else self.simulation.content_hash()


JobSpec = GridJobSpec | EvaluationJobSpec


def job_spec_from_dict(d: Mapping[str, Any]) -> JobSpec:
    """A stored job spec of either kind -> its typed spec (SpecError if this version cannot read it)."""
    if isinstance(d, (GridJobSpec, EvaluationJobSpec)):
        return d
    if isinstance(d, Mapping) and d.get("kind") == "evaluation":
        return EvaluationJobSpec.from_dict(d)
    return GridJobSpec.from_dict(d)
