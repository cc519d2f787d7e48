"""In-process processing of chunks: decode -> filter -> write. The Ray workers wrap this.

A :class:`ChunkProcessor` holds the per-object state that is expensive to build (the
grid plan, the FCL BVH, the KD-tree) so a worker builds it once per object and
then processes many chunks.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .chunkio import write_chunk
from .filters import FeasibilityFilter, outcome_counts
from .grid import GridPlan, GridSpec
from .objects import GraspObject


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

    def to_dict(self) -> dict:
        return asdict(self)


class ChunkProcessor:
    """Filters and writes chunks of one object's grid."""

    def __init__(self, obj: GraspObject, spec: GridSpec, *, include_rejected: bool = False):
        self.obj = obj
        self.spec = spec
        self.plan = GridPlan.build(obj.bounds, spec)
        self.filter = FeasibilityFilter(obj, spec.gripper_description())
        self.include_rejected = include_rejected

    def process(self, k: int, out_root: str | Path) -> ChunkSummary:
        t0 = time.perf_counter()
        chunk = self.plan.chunk(k)
        outcomes = self.filter.classify(chunk.positions, chunk.quats)
        t1 = time.perf_counter()
        path = write_chunk(out_root, self.obj.object_id, self.spec, chunk, outcomes, include_rejected=self.include_rejected)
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
            write_seconds=t2 - t1,
        )


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            h.update(block)
    return h.hexdigest()
