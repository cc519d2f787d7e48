"""In-process processing of chunks: decode -> filter -> (simulate) -> write. The Ray workers wrap this.

A :class:`ChunkProcessor` holds the per-object state that is expensive to build (the
grid plan, the FCL BVH, the KD-tree, and with a simulation spec the compiled MuJoCo
model and its convex decomposition) so a worker builds it once per object and then
processes many chunks.

With ``sim_spec`` the feasible poses of each chunk are simulated (see
:mod:`graspgrid.simulation`) and the chunk file's simulation columns are filled; its
metadata carries ``sim_spec.to_dict()``. :func:`simulate_chunk_file` fills the
simulation columns of a chunk file written earlier without simulation.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from graspgrid.errors import ChunkFileError
from graspgrid.filtering import Outcome, make_filter, outcome_counts
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver
from graspgrid.io.chunkio import ChunkMeta, read_chunk, with_sim_columns, write_chunk, write_table_atomic
from graspgrid.objects.mesh import GraspObject

if TYPE_CHECKING:  # the simulation imports MuJoCo; keep it out of filter-only workers
    from graspgrid.simulation.spec import SimulationSpec


@dataclass(frozen=True)
class ChunkSummary:
    """The small manifest a processed chunk returns (no pose data)."""

    object_id: str
    grid_hash: str
    chunk: int
    poses: int
    counts: dict[str, int]
    rows: int
    path: str
    sha256: str
    filter_seconds: float
    write_seconds: float
    simulated: int = 0  # feasible poses simulated (0 without a simulation spec)
    succeeded: int = 0  # of those, object_in_gripper
    unstable: int = 0  # of those, sim_status "unstable"
    sim_seconds: float = 0.0
    sim_hash: str | None = None  # SimulationSpec.content_hash() when simulated

    def to_dict(self) -> dict:
        return asdict(self)


class ChunkProcessor:
    """Filters (and optionally simulates) and writes chunks of one object's grid.

    sim_spec : simulate feasible poses with this spec (None: filter only).
    sim_threads : MuJoCo rollout threads. sim_batch_size : grasps per rollout call.
    sim_cache_dir : convex-decomposition cache directory (default: see
        graspgrid.simulation.decomposition). Results do not depend on the last three.
    filter_kind : "fast" (default, :class:`graspgrid.filtering.fast.FastFeasibilityFilter`) or
        "exact" (:class:`FeasibilityFilter`); both give identical outcomes.
    grippers : where the spec's gripper is found (a worker's resolver reads its results store);
        default: the built-ins only.
    """

    def __init__(
        self,
        obj: GraspObject,
        spec: GridSpec,
        *,
        include_rejected: bool = False,
        sim_spec: SimulationSpec | None = None,
        sim_threads: int = 1,
        sim_batch_size: int = 64,
        sim_cache_dir: str | Path | None = None,
        filter_kind: str = "fast",
        grippers: GripperResolver = BUILTIN_GRIPPERS,
    ):
        self.obj = obj
        self.spec = spec
        self.gripper = spec.gripper_description(grippers)  # SpecError if it is not the geometry the spec names
        self.plan = GridPlan.build(obj.bounds, spec, self.gripper)
        self.filter = make_filter(obj, self.gripper, filter_kind)
        self.include_rejected = include_rejected
        self.sim_spec = sim_spec
        self.simulator = None
        if sim_spec is not None:
            from graspgrid.simulation.rollout import GraspSimulator

            if sim_spec.gripper != spec.gripper:
                from graspgrid.errors import SpecError

                raise SpecError(f"simulation gripper {sim_spec.gripper!r} != grid gripper {spec.gripper!r}")
            self.simulator = GraspSimulator(
                obj, sim_spec, nthread=sim_threads, batch_size=sim_batch_size, cache_dir=sim_cache_dir, gripper=self.gripper
            )

    def process(self, k: int, out_root: str | Path) -> ChunkSummary:
        t0 = time.perf_counter()
        chunk = self.plan.chunk(k)
        outcomes = self.filter.classify(chunk.positions, chunk.quats)
        t1 = time.perf_counter()
        sim_cols, sim_dict, simulated, succeeded, unstable = None, None, 0, 0, 0
        if self.simulator is not None:
            assert self.sim_spec is not None  # __init__ builds the simulator from it
            feas = np.asarray(outcomes) == Outcome.FEASIBLE
            res = self.simulator.simulate(poses_to_matrices(chunk.positions[feas], chunk.quats[feas]))
            sim_cols, sim_dict = res.columns(), self.sim_spec.to_dict()
            simulated, succeeded, unstable = len(res), res.succeeded, res.unstable
        ts = time.perf_counter()
        path = write_chunk(
            out_root,
            self.obj.object_id,
            self.spec,
            chunk,
            outcomes,
            include_rejected=self.include_rejected,
            sim_columns=sim_cols,
            simulation_spec=sim_dict,
        )
        t2 = time.perf_counter()
        counts = outcome_counts(outcomes)
        rows = len(chunk) if self.include_rejected else counts["feasible"]
        return ChunkSummary(
            object_id=self.obj.object_id,
            grid_hash=self.spec.content_hash(),
            chunk=k,
            poses=len(chunk),
            counts=counts,
            rows=rows,
            path=str(path),
            sha256=file_sha256(path),
            filter_seconds=t1 - t0,
            write_seconds=t2 - ts,
            simulated=simulated,
            succeeded=succeeded,
            unstable=unstable,
            sim_seconds=ts - t1,
            sim_hash=self.sim_spec.content_hash() if self.sim_spec is not None else None,
        )

    def close(self) -> None:
        """Release the simulator's thread pool (if any)."""
        if self.simulator is not None:
            self.simulator.close()


@dataclass(frozen=True)
class FillSummary:
    """What :func:`simulate_chunk_file` did to one chunk file."""

    path: str
    rows: int
    simulated: int
    succeeded: int
    unstable: int
    sim_seconds: float
    sha256: str

    def to_dict(self) -> dict:
        return asdict(self)


def simulate_chunk_file(path: str | Path, obj: GraspObject, simulator) -> FillSummary:
    """Fill the simulation columns of the chunk file at ``path`` in place (atomically).

    ``simulator`` is a :class:`graspgrid.simulation.GraspSimulator` for ``obj``; the
    file's feasible rows are simulated and its metadata gets the simulation spec.
    Raises :class:`ChunkFileError` if the file belongs to another object.
    """
    path = Path(path)
    table, meta = read_chunk(path)
    if meta.object_id != obj.object_id:
        raise ChunkFileError(f"{path}: chunk of object {meta.object_id}, not of {obj.object_id} ({obj.name})")
    outcome = np.asarray(table.column("outcome").to_pylist(), dtype=object)
    feas = outcome == "feasible"
    pos = np.stack([table.column(c).to_numpy() for c in ("position_x", "position_y", "position_z")], axis=1)[feas]
    quat = np.stack([table.column(c).to_numpy() for c in ("quat_w", "quat_x", "quat_y", "quat_z")], axis=1)[feas]
    res = simulator.simulate(poses_to_matrices(pos, quat))
    new_meta = ChunkMeta(**{**asdict(meta), "simulation_spec": simulator.spec.to_dict()})
    write_table_atomic(with_sim_columns(table, res.columns()), new_meta, path)
    return FillSummary(
        path=str(path),
        rows=table.num_rows,
        simulated=len(res),
        succeeded=res.succeeded,
        unstable=res.unstable,
        sim_seconds=res.seconds,
        sha256=file_sha256(path),
    )


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            h.update(block)
    return h.hexdigest()
