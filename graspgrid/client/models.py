"""The client's typed results: frozen dataclasses of the fields used most, each with the whole response as ``raw``
(:meth:`_Result.of` builds one from a response's JSON; fields it lacks stay at their defaults' None / "" / 0)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TypeVar

TERMINAL = ("succeeded", "failed", "cancelled")

T = TypeVar("T", bound="_Result")


@dataclass(frozen=True)
class _Result:
    raw: dict = field(repr=False)

    @classmethod
    def of(cls: type[T], d: dict) -> T:
        names = [f for f in cls.__dataclass_fields__ if f != "raw"]
        return cls(raw=d, **{n: d.get(n) for n in names})


@dataclass(frozen=True)
class ObjectInfo(_Result):
    """An uploaded object: ``object_id`` (content hash), name, bounds [[lo], [hi]] [m], volume [m^3], repaired."""

    object_id: str = ""
    name: str = ""
    bounds: list | None = None
    volume: float | None = None
    repaired: bool | None = None


@dataclass(frozen=True)
class GripperInfo(_Result):
    """A gripper: ``id`` (a built-in's name or an upload's content hash), name, source, max_opening [m]."""

    id: str = ""
    name: str = ""
    source: str = ""
    content_hash: str = ""
    max_opening: float | None = None
    num_parts: int | None = None
    kinematics: str = ""
    default: bool = False


@dataclass(frozen=True)
class Plan(_Result):
    """What a job would be: poses and chunks (exact), whether it needs ``confirm``, estimates with a budget."""

    object_id: str = ""
    grid_hash: str = ""
    poses: int = 0
    chunks: int = 0
    chunk_size: int = 0
    confirm_required: bool = False
    estimate: dict | None = None


class _Task:
    """What jobs, evaluations and benchmarks share: an id, a state, chunk counts."""

    state: str
    chunks: dict | None
    error: str | None

    @property
    def id(self) -> str:
        raise NotImplementedError

    @property
    def finished(self) -> bool:
        return self.state in TERMINAL

    @property
    def progress(self) -> tuple[int, int]:
        """(chunks done, chunks total)."""
        c = self.chunks or {}
        return int(c.get("done") or 0), int(c.get("total") or 0)


@dataclass(frozen=True)
class Job(_Result, _Task):
    """A grid job's status: state, chunks {total, done, failed}, poses {total, feasible, simulated, succeeded, ...}."""

    job_id: str = ""
    state: str = ""
    object_id: str = ""
    grid_hash: str = ""
    spec: dict | None = None
    chunks: dict | None = None
    poses: dict | None = None
    rows: int = 0
    throughput: float | None = None
    eta_s: float | None = None
    error: str | None = None

    @property
    def id(self) -> str:
        return self.job_id


@dataclass(frozen=True)
class Evaluation(_Result, _Task):
    """A sampler evaluation's status: samples, result (cov1 per ε, precision, ...) once succeeded, links."""

    evaluation_id: str = ""
    state: str = ""
    reference_job_id: str = ""
    sampler: str = ""
    params: dict | None = None
    samples: dict | None = None
    chunks: dict | None = None
    result: dict | None = None
    links: dict | None = None
    error: str | None = None

    @property
    def id(self) -> str:
        return self.evaluation_id


@dataclass(frozen=True)
class Benchmark(_Result, _Task):
    """A grasp set scored against a reference job (``POST /v1/benchmarks``): state, chunks, grasps {total, checked,
    feasible, simulated, succeeded}, result (precision, cov1 per ε, ...) once succeeded, links."""

    benchmark_id: str = ""
    state: str = ""
    reference_job_id: str = ""
    grasp_set: str = ""
    name: str = ""
    object_id: str = ""
    chunks: dict | None = None
    grasps: dict | None = None
    result: dict | None = None
    links: dict | None = None
    error: str | None = None

    @property
    def id(self) -> str:
        return self.benchmark_id


@dataclass(frozen=True)
class GraspSetInfo(_Result):
    """An uploaded grasp set: ``id`` (its content address), name, number of grasps, the format it was read as,
    whether it has scores, the gripper whose hand frame it was converted to."""

    id: str = ""
    name: str = ""
    grasps: int = 0
    format: str = ""
    has_scores: bool = False
    gripper: str = ""


@dataclass(frozen=True)
class Manifest(_Result):
    """A job's results: committed chunks (chunk, relpath, rows, sha256, bytes, ...), rows, where the dataset is."""

    job_id: str = ""
    state: str = ""
    num_chunks: int = 0
    chunks_committed: int = 0
    rows: int = 0
    dataset: str = ""
    chunks: list = field(default_factory=list)
