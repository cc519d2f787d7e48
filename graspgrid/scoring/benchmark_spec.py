"""The benchmark spec: scoring an external grasp set against a finished dense reference.

A *benchmark* takes a stored grasp set (``grasp_sets/<id>.npz`` in the results store,
:mod:`graspgrid.io.grasp_set_store`; poses (N,4,4) of the ACRONYM hand frame in the object
frame [m], optional per-grasp scores), checks every grasp with the reference's gripper filter
(collision / empty closing region: infeasible, a failure counted apart), simulates the
feasible ones with the reference's exact simulation spec, and scores the set with the
paper's metrics (:mod:`graspgrid.scoring.grasp_set_score`).

:class:`BenchmarkSpec` is what to compute: the set (its id and size), chunking, the cov1
radii ε [rad of ρ] (None: 1× and 2× the reference's resolution, as evaluations), the robust
set (None: robustness radius = the largest ε, γ = 0.5), ρ's weight ω [rad/m], the gripper.
:class:`BenchmarkJobSpec` binds it to a reference job; its stored form has ``"kind":
"benchmark"`` (a new kind: the stored forms and content hashes of grid and evaluation specs
are untouched). Chunk k (0 ≤ k < num_grasp_chunks) checks grasps [k·chunk_samples,
(k+1)·chunk_samples) of the set; chunk ``num_grasp_chunks`` (gated) scores them all.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace

from graspgrid import validate
from graspgrid.errors import ChunkRangeError, SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.grippers.resolver import gripper_ref_hash
from graspgrid.scoring.evaluation_spec import MAX_CHECKPOINTS, MAX_MISSED, RobustSpec, _radii, default_eps
from graspgrid.scoring.metrics import OMEGA, omega_value
from graspgrid.simulation.spec import SimulationSpec, build_sim_spec

BENCHMARK_VERSION = 1
MAX_GRASPS = 10_000_000  # grasps of one set, the hard cap (deployments set a lower one)
MAX_CHUNK_GRASPS = 100_000
GRASP_SET_ID = re.compile(r"^[0-9a-f]{16}$")
DISPLAY_FIELDS = ("eps_source", "name")


@dataclass(frozen=True)
class BenchmarkSpec:
    """What a benchmark of one grasp set computes (see the module docstring).

    grasp_set : the stored set's id (16 hex digits). grasps : its size N. has_scores : it carries scores.
    chunk_samples : grasps per chunk (one task). eps : cov1 radii [rad] (None: from the reference).
    robust : the robust set robust_{ε,γ}(R) (None: from eps when bound). missed_k, checkpoints : as evaluations.
    gripper / gripper_hash : the gripper the set's frame was converted for (must be the reference's).
    omega : ρ's weight [rad/m]. eps_source, name : display only (not hashed).
    """

    grasp_set: str
    grasps: int
    has_scores: bool = False
    chunk_samples: int = 1000
    eps: tuple[float, ...] | None = None
    robust: RobustSpec | None = None
    missed_k: int = 20
    checkpoints: int = 12
    gripper: str = DEFAULT_GRIPPER
    gripper_hash: str = ""
    omega: float = OMEGA
    eps_source: str | None = field(default=None, compare=False)
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.grasp_set, str) or not GRASP_SET_ID.match(self.grasp_set):
            raise SpecError(f"grasp_set must be a grasp set id (16 hex digits, from POST /v1/grasp-sets), got {self.grasp_set!r}")
        for name, lo, hi in (
            ("grasps", 1, MAX_GRASPS),
            ("chunk_samples", 1, MAX_CHUNK_GRASPS),
            ("missed_k", 0, MAX_MISSED),
            ("checkpoints", 1, MAX_CHECKPOINTS),
        ):
            object.__setattr__(self, name, validate.integer(name, getattr(self, name), lo, hi))
        if not isinstance(self.has_scores, bool):
            raise SpecError(f"has_scores must be true or false, got {self.has_scores!r}")
        object.__setattr__(self, "eps", None if self.eps is None else _radii(self.eps))
        if self.robust is not None:
            object.__setattr__(self, "robust", RobustSpec.from_dict(self.robust))
        if not isinstance(self.gripper, str):
            raise SpecError(f"gripper must be a name, got {self.gripper!r}")
        object.__setattr__(self, "gripper_hash", gripper_ref_hash(self.gripper, self.gripper_hash))
        object.__setattr__(self, "omega", omega_value(self.omega))
        if not isinstance(self.name, str) or len(self.name) > 256:
            raise SpecError(f"name must be text of at most 256 characters, got {self.name!r}")

    @property
    def num_grasp_chunks(self) -> int:
        return -(-self.grasps // self.chunk_samples)

    def chunk_range(self, k: int) -> tuple[int, int]:
        """[start, stop) of the grasps of chunk ``k``; ChunkRangeError outside."""
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < self.num_grasp_chunks:
            raise ChunkRangeError(f"grasp chunk must be an integer in [0, {self.num_grasp_chunks}), got {k!r}")
        return k * self.chunk_samples, min(self.grasps, (k + 1) * self.chunk_samples)

    def with_reference_eps(self, grid: GridSpec) -> BenchmarkSpec:
        """Explicit radii (1× and 2× the grid's resolution when none are named) and robust set (largest ε, γ 0.5)."""
        spec = self
        if spec.eps is None:
            eps, source = default_eps(grid.step, grid.so3_level, spec.omega)
            spec = replace(spec, eps=eps, eps_source=source)
        if spec.robust is None:
            assert spec.eps is not None
            spec = replace(spec, robust=RobustSpec(eps=max(spec.eps), gamma=0.5))
        return spec

    def to_dict(self) -> dict:
        d = {
            "version": BENCHMARK_VERSION,
            "grasp_set": self.grasp_set,
            "grasps": self.grasps,
            "has_scores": self.has_scores,
            "chunk_samples": self.chunk_samples,
            "eps": None if self.eps is None else list(self.eps),
            "robust": None if self.robust is None else self.robust.to_dict(),
            "missed_k": self.missed_k,
            "checkpoints": self.checkpoints,
            "gripper": self.gripper,
            "gripper_hash": self.gripper_hash,
            "omega": self.omega,
        }
        if self.eps_source is not None:
            d["eps_source"] = self.eps_source
        if self.name:
            d["name"] = self.name
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> BenchmarkSpec:
        if not isinstance(d, Mapping):
            raise SpecError(f"benchmark spec must be an object of fields, got {type(d).__name__}")
        d = dict(d)
        version = d.pop("version", BENCHMARK_VERSION)
        if version != BENCHMARK_VERSION:
            raise SpecError(f"benchmark spec version {version!r} is not {BENCHMARK_VERSION}")
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise SpecError(f"unknown benchmark spec fields: {unknown}")
        missing = sorted(k for k in ("grasp_set", "grasps") if k not in d)
        if missing:
            raise SpecError(f"benchmark spec lacks {missing}")
        return cls(**d)

    def content_hash(self) -> str:
        return _hash({k: v for k, v in self.to_dict().items() if k not in DISPLAY_FIELDS})


@dataclass(frozen=True)
class BenchmarkJobSpec:
    """A benchmark bound to its reference: what the ledger stores for a benchmark job (``kind`` "benchmark").

    simulation : the reference's simulation spec, which labels the feasible grasps (None: the reference was
    not simulated; then R is its feasible set and there is no precision).
    """

    benchmark: BenchmarkSpec
    object_id: str
    reference_job_id: str
    grid: GridSpec
    simulation: SimulationSpec | None = None

    kind = "benchmark"

    def __post_init__(self) -> None:
        if not isinstance(self.benchmark, BenchmarkSpec):
            raise SpecError(f"benchmark must be a BenchmarkSpec, got {type(self.benchmark).__name__}")
        if not isinstance(self.grid, GridSpec):
            raise SpecError(f"grid must be a GridSpec, got {type(self.grid).__name__}")
        for name in ("object_id", "reference_job_id"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise SpecError(f"{name} must be a non-empty string, got {getattr(self, name)!r}")
        if self.benchmark.eps is None or self.benchmark.robust is None:
            raise SpecError("benchmark.eps and benchmark.robust must be explicit in a job (resolved against the reference)")
        if self.benchmark.gripper != self.grid.gripper or (
            self.grid.gripper_hash and self.benchmark.gripper_hash != self.grid.gripper_hash
        ):
            raise SpecError(
                f"gripper: grasp set {self.benchmark.grasp_set} was converted for gripper {self.benchmark.gripper!r}, but "
                f"reference job {self.reference_job_id} was computed with {self.grid.gripper!r}: upload the set again "
                f"with gripper={self.grid.gripper}"
            )

    @property
    def num_grasp_chunks(self) -> int:
        return self.benchmark.num_grasp_chunks

    def to_dict(self) -> dict:
        return {
            "kind": "benchmark",
            "version": BENCHMARK_VERSION,
            "object_id": self.object_id,
            "reference_job_id": self.reference_job_id,
            "grid": self.grid.to_dict(),
            "simulation": None if self.simulation is None else self.simulation.to_dict(),
            "benchmark": self.benchmark.to_dict(),
        }

    @classmethod
    def from_dict(cls, d) -> BenchmarkJobSpec:
        if isinstance(d, BenchmarkJobSpec):
            return d
        if not isinstance(d, Mapping) or d.get("kind") != "benchmark":
            raise SpecError("not a benchmark job spec (kind != 'benchmark')")
        if d.get("version", BENCHMARK_VERSION) != BENCHMARK_VERSION:
            raise SpecError(f"benchmark job spec version {d.get('version')!r} is not {BENCHMARK_VERSION}")
        try:
            return cls(
                benchmark=BenchmarkSpec.from_dict(d["benchmark"]),
                object_id=d["object_id"],
                reference_job_id=d["reference_job_id"],
                grid=GridSpec.from_dict(d["grid"]),
                simulation=build_sim_spec(d.get("simulation")),
            )
        except KeyError as e:
            raise SpecError(f"benchmark job spec lacks field {e.args[0]!r}") from None

    def content_hash(self) -> str:
        d = self.to_dict()
        return _hash({**d, "benchmark": {k: v for k, v in d["benchmark"].items() if k not in DISPLAY_FIELDS}})


def _hash(d: dict) -> str:
    blob = json.dumps(d, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:16]
