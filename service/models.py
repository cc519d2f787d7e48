"""Request and response models of the /v1 API (bounded fields; units in descriptions)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints, ValidationInfo, field_validator, model_validator

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import MAX_CHUNK, MAX_STEP, MIN_CHUNK, MIN_STEP
from graspgrid.geometry.so3 import so3_grid_size
from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.samplers import PARAM_NAMES, sampler_params
from graspgrid.samplers.params import MAX_TEXT
from graspgrid.scoring.metrics import MAX_OMEGA, OMEGA_PAPER, omega_value, parse_eps
from graspgrid.simulation.spec import SimulationSpec

OBJECT_ID = r"^[0-9a-f]{16}$"
GRIPPER_REF = r"^[A-Za-z0-9_-]{1,64}$"  # a built-in's name or an uploaded gripper's id: never a path
JOB_ID = r"^[0-9a-f]{32}$"
JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]
MeshFormat = Literal["obj", "stl", "ply", "glb", "off"]


class Strict(BaseModel):
    # Every number finite: NaN and ±Infinity are refused with the field named (the request gate
    # refuses them in JSON bodies already; this holds for models built any other way too).
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ObjectInfo(Strict):
    object_id: str = Field(description="content hash of the processed geometry (16 hex digits)")
    name: str
    bounds: list[list[float]] = Field(description="axis-aligned bounds [[xmin,ymin,zmin],[xmax,ymax,zmax]] in metres")
    volume: float = Field(description="enclosed volume [m^3]")
    repaired: bool = Field(description="the surface had to be rebuilt into a closed solid")
    created_at: float | None = Field(None, description="unix time [s] of the first upload of this geometry")


class ObjectList(Strict):
    objects: list[ObjectInfo] = Field(description="uploaded objects, newest first")
    total: int = Field(description="objects in the ledger")
    limit: int
    offset: int


# The largest SO(3) level a REST job may ask for. A plan holds 88 bytes per orientation in the controller
# and in every worker: L = 4 (294,912 orientations, 3.75°, half the paper's 7.5°) is 26 MB; L = 5 would be
# 208 MB and L = 7 13 GB, while the pose limit cannot bound them (at a 0.1 m step a small object has ~1
# pose per orientation). The CLI, on the user's own machine, allows up to graspgrid.geometry.so3.MAX_LEVEL.
MAX_JOB_LEVEL = 4
REST_STEP, REST_LEVEL = 0.02, 1  # an omitted grid is `graspgrid run`'s coarse one, never the paper's 10^9 poses


class GridRequest(Strict):
    step: float = Field(
        REST_STEP,
        ge=MIN_STEP,
        le=MAX_STEP,
        description="lattice spacing [m]; default 0.02 (`graspgrid run`'s coarse grid; the paper's is 0.005)",
    )
    so3_level: int = Field(
        REST_LEVEL,
        ge=0,
        le=MAX_JOB_LEVEL,
        description=f"Hopf SO(3) grid level L: 72 * 8^L orientations (at most L = {MAX_JOB_LEVEL}: "
        f"{so3_grid_size(MAX_JOB_LEVEL):,}); default 1 (the paper's is 3)",
    )
    gripper: str = Field(
        DEFAULT_GRIPPER,
        pattern=GRIPPER_REF,
        description="gripper: a built-in's name or an uploaded gripper's id (GET /v1/grippers); the job's simulation uses it too",
    )


def _default_simulation() -> dict[str, Any]:
    return SimulationSpec().to_dict()


class JobRequest(Strict):
    object_id: str = Field(pattern=OBJECT_ID, description="id returned by POST /v1/objects")
    grid: GridRequest = Field(default_factory=GridRequest)
    chunk_size: int = Field(1 << 17, ge=MIN_CHUNK, le=MAX_CHUNK, description="grasp ids (poses) per chunk")
    simulation: dict[str, Any] | None = Field(
        default_factory=_default_simulation,
        description="MuJoCo simulation spec (graspgrid.simulation.SimulationSpec fields). Omitted: the default "
        "SimulationSpec, as `graspgrid run` does; null: filter only, no simulation",
    )
    simulate: bool = Field(
        True,
        description="simulate the feasible poses (default); false: filter only, like "
        "`graspgrid run --no-simulate` (then leave `simulation` out or null)",
    )
    include_rejected: bool = Field(False, description="also write collision/empty poses (default: feasible only)")
    confirm: bool = Field(
        False,
        description="start the job even though its grid has more poses than GRASPGRID_CONFIRM_POSES (default 5e7; "
        "the paper's 5 mm / L = 3 grid of a YCB object is ~10^9): POST /v1/plans tells the size first",
    )

    @field_validator("simulation")
    @classmethod
    def _small(cls, v):
        if v is not None and len(v) > 64:
            raise ValueError("simulation spec has more than 64 fields")
        return v

    @model_validator(mode="after")
    def _simulate_or_not(self) -> JobRequest:
        if not self.simulate:
            if "simulation" in self.model_fields_set and self.simulation is not None:
                raise ValueError("simulate is false but a simulation spec was given: drop one of them")
            self.simulation = None
        return self


class EstimateInterval(Strict):
    estimate: float
    lo95: float = Field(description="lower end of the 95 % interval")
    hi95: float = Field(description="upper end of the 95 % interval")


class PlanEstimate(Strict):
    """Estimates from a seeded random sample of the grid, filtered and simulated for real (graspgrid.planner)."""

    sample: dict[str, int] = Field(description="blocks / poses sampled, of how many; feasible, simulated, held in the sample; seed")
    feasible: EstimateInterval = Field(description="feasible poses in the whole grid")
    held: EstimateInterval | None = Field(None, description="poses held through shaking (simulated jobs)")
    rates: dict[str, float | None] = Field(description="poses filtered / grasps simulated per CPU-second, measured on the sample")
    cpu_seconds: dict[str, float] = Field(description="CPU-seconds per phase: filter, simulation (whole job), decomposition_per_worker")
    result_bytes: int = Field(description="bytes of the job's chunk files")
    wall_s: dict[str, float] = Field(description="wall seconds on N cores (key N), under `assumes`")
    planner: dict[str, float] = Field(description="the planner's own CPU-seconds and budget")
    assumes: str


class PlanInfo(Strict):
    object_id: str
    grid_hash: str = Field(description="content hash of the grid spec (16 hex digits), as the job would have")
    poses: int = Field(description="poses in the grid (exact)")
    chunks: int = Field(description="chunks the job would be split into")
    chunk_size: int
    confirm_required: bool = Field(
        description='the job needs "confirm": true (poses > confirm_poses, or the estimate\'s CPU-hours > confirm_cpu_hours)'
    )
    confirm_poses: int = Field(description="GRASPGRID_CONFIRM_POSES")
    confirm_cpu_hours: float = Field(description="GRASPGRID_CONFIRM_CPU_HOURS (held to an estimate of this spec made within the hour)")
    estimated_cpu_hours: float | None = Field(None, description="with ?budget_s > 0: filter + simulation CPU-hours of the whole job")
    max_job_poses: int = Field(description="GRASPGRID_MAX_JOB_POSES: larger grids are refused")
    estimate: PlanEstimate | None = Field(None, description="with ?budget_s > 0: what the job would find and cost")


class GripperInfo(Strict):
    default: bool = Field(False, description="the gripper a job or evaluation uses when it names none")
    id: str = Field(description="what a job's grid.gripper names: a built-in's name, or an uploaded gripper's content hash")
    name: str = Field(description="the gripper file's name")
    source: Literal["builtin", "uploaded"]
    content_hash: str = Field(description="content hash of the geometry and limits (16 hex digits); an uploaded gripper's id")
    max_opening: float = Field(description="distance between the open pads [m]")
    num_parts: int = Field(description="convex collision parts (palm, fingers, linkage members)")
    kinematics: Literal["prismatic", "linkage"]


class GripperList(Strict):
    grippers: list[GripperInfo]
    limit: int
    offset: int


class ChunkCounts(Strict):
    total: int
    done: int
    failed: int


class PoseCounts(Strict):
    total: int = Field(description="poses in the grid")
    enumerated: int = Field(description="poses of committed chunks")
    feasible: int
    empty: int
    collision: int
    simulated: int
    succeeded: int = Field(description="simulated grasps that held the object")


class ChunkError(Strict):
    chunk: int
    state: str
    attempts: int
    error: str | None


class _Lifecycle(Strict):
    """What grid jobs and evaluations share: state, spec, timestamps, chunk counts, errors."""

    state: JobState
    object_id: str
    spec: dict[str, Any]
    cancel_requested: bool
    created_at: float = Field(description="unix time [s]")
    started_at: float | None
    finished_at: float | None
    chunks: ChunkCounts
    error: str | None
    errors: list[ChunkError]


class JobStatus(_Lifecycle):
    job_id: str
    grid_hash: str
    poses: PoseCounts
    rows: int = Field(description="rows in the results dataset")
    throughput: float = Field(description="poses per second since the job started")
    eta_s: float | None = Field(description="estimated seconds to finish at the current throughput")
    attempts: dict[str, int]


class JobList(Strict):
    jobs: list[JobStatus]
    limit: int
    offset: int


class ManifestChunk(Strict):
    chunk: int
    relpath: str = Field(description="path of the chunk file inside the job's dataset")
    rows: int
    poses: int
    sha256: str
    bytes: int
    counts: dict[str, int]
    attempt: int


class Manifest(Strict):
    job_id: str
    state: JobState
    object_id: str
    grid_hash: str
    store: str
    dataset: str
    num_chunks: int
    spec: dict[str, Any]
    chunks_committed: int
    chunks_failed: int
    total_poses: int
    rows: int = Field(description="rows in the committed chunks")
    chunks: list[ManifestChunk]
    limit: int
    offset: int


class Health(Strict):
    status: str
    checks: dict[str, bool] = Field(default_factory=dict)


# ------------------------------------------------------------------ evaluations

SamplerName = Literal["uniform", "zhou", "approach", "antipodal"]
ParamName = Literal[PARAM_NAMES]  # the paper's names, every sampler's together
ParamText = Annotated[str, StringConstraints(max_length=MAX_TEXT)]  # 'pi/6' (graspgrid.samplers.params grammar) or a qmc kind
# A radius in rad, or a text with a unit ('20mm', '20 mm-deg', '0.17 rad'): graspgrid.scoring.metrics.parse_eps, the CLI's
# --eps parser, turns it into rad under the request's omega.
EpsValue = Annotated[float, Field(ge=0, le=10)] | Annotated[str, StringConstraints(max_length=32)]
EPS_UNITS_HELP = "a number [rad of ρ], or a text with a unit: '20mm', '20 mm-deg' or '20deg' (the ρ of 20 mm under omega), '0.17 rad'"


class RobustRequest(Strict):
    eps: EpsValue = Field(description=f"robustness radius ε of robust_ε(g): {EPS_UNITS_HELP}; stored in rad")
    gamma: float = Field(0.5, ge=0, le=1, description="robust set threshold γ: robust_ε(r) ≥ γ")


class EvaluationRequest(Strict):
    reference_job_id: str = Field(pattern=JOB_ID, description="a succeeded grid job of the object (the dense reference)")
    sampler: SamplerName
    params: dict[ParamName, float | ParamText] = Field(
        default_factory=dict,
        max_length=8,
        description="sampler parameters by the paper's names: alpha, beta [rad], s_min [m], spacing [m] (zhou), "
        "qmc = none | sobol | halton; a number, or a string of numbers, pi, + - * / and parentheses "
        "('pi/6'; at most 64 characters, |every value| <= 1e6)",
    )
    n: int = Field(ge=1, le=10_000_000, description="budget: feasible samples to draw")
    chunk_samples: int = Field(1000, ge=1, le=1_000_000, description="feasible samples per chunk (one Ray task)")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="chunk k draws from random stream (seed, k)")
    eps: list[EpsValue] | None = Field(
        None,
        min_length=1,
        max_length=16,
        description=f"cov1 radii ε, each {EPS_UNITS_HELP} (stored in rad); default (null): 1x and 2x the "
        "reference's resolution omega*step + (60°/2^L)/2, resolved at submission (the stored spec names them, with eps_source)",
    )
    robust: RobustRequest | None = Field(None, description="also compute robust coverage against robust_{ε,γ}(R)")
    missed_k: int = Field(20, ge=0, le=10_000, description="how many farthest ('missed') reference grasps to list")
    checkpoints: int = Field(12, ge=1, le=100, description="log-spaced checkpoints of the coverage curves")
    simulate: bool | None = Field(None, description="simulate the samples (default: when the reference was simulated)")
    gripper: str = Field(
        DEFAULT_GRIPPER,
        pattern=r"^[A-Za-z0-9_-]{1,64}$",
        description="the samples' gripper: a built-in's name or an uploaded gripper's id (no paths); must be the reference grid's gripper",
    )
    omega: Annotated[float, Field(gt=0, le=MAX_OMEGA)] | Literal["paper", "graspgrid-v1"] = Field(
        OMEGA_PAPER,
        description="ρ's weight ω [rad/m] in ρ = ω|Δt| + arccos|<q,q'>|, or a reading's name: 'paper' "
        "(default, π/360 rad per mm = 8.72665 rad/m: 1 mm of translation == a pure 1° "
        "rotation) or 'graspgrid-v1' (π/180 rad per mm = 17.4533 rad/m); part of the spec",
    )

    @model_validator(mode="after")
    def _eps_in_rad(self) -> EvaluationRequest:
        """Radii with units ('20mm') to rad under this request's omega, as the CLI reads --eps; the field named if one is bad."""
        omega = omega_value(self.omega)

        def rad(where: str, e) -> float:
            try:
                v = parse_eps(e, omega)
            except SpecError as err:
                raise ValueError(f"{where}: {err}") from None
            if not v <= 10:
                raise ValueError(f"{where}: every ε must be in [0, 10] rad, got {e!r} = {v:.6g} rad")
            return v

        if self.eps is not None:
            self.eps = [rad(f"eps[{i}]", e) for i, e in enumerate(self.eps)]
        if self.robust is not None:
            self.robust.eps = rad("robust.eps", self.robust.eps)
        return self

    @field_validator("params")
    @classmethod
    def _parsed_params(cls, v, info: ValidationInfo):
        """Parse the values here (bounded grammar, graspgrid.samplers.params), before any reference lookup.

        The values stay as written: the spec parses them again and keeps the texts ('pi/6') as labels.
        """
        if "sampler" not in info.data:
            return v  # the sampler name itself is invalid, and reported
        try:
            sampler_params(info.data["sampler"], v)
            return v
        except SpecError as e:
            raise ValueError(str(e)) from None


class EvaluationSummary(Strict):
    cov1: dict[str, float | None] = Field(description="final cov1 per ε (keys: ε in rad)")
    robust_coverage: dict[str, float | None] | None
    precision: float | None = Field(description="share of samples that held the object in simulation")
    grid_precision: float | None = Field(description="share of samples whose grid cell is a successful grid grasp")
    samples: int
    references: int = Field(description="successful grasps in the reference")
    cpu_seconds: float = Field(description="CPU-seconds of sampling + filtering + simulation, all chunks")


class SampleCounts(Strict):
    budget: int
    drawn: int = Field(description="feasible samples in committed chunks")
    candidates: int = Field(description="candidate poses drawn for them (feasible share = drawn / candidates)")
    simulated: int
    succeeded: int


class EvaluationStatus(_Lifecycle):
    evaluation_id: str
    reference_job_id: str
    sampler: str
    params: dict[str, Any]
    samples: SampleCounts
    cpu_seconds: float = Field(description="CPU-seconds of the committed sample chunks")
    result: EvaluationSummary | None = Field(description="final figures once succeeded")
    links: dict[str, str] = Field(description="result downloads, relative to this URL's root")


class EvaluationList(Strict):
    evaluations: list[EvaluationStatus]
    limit: int
    offset: int
