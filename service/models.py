"""Request and response models of the /v1 API (bounded fields; units in descriptions)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from graspgrid.grid import MAX_CHUNK, MAX_STEP, MIN_CHUNK, MIN_STEP
from graspgrid.so3 import MAX_LEVEL

OBJECT_ID = r"^[0-9a-f]{16}$"
JOB_ID = r"^[0-9a-f]{32}$"
JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]
MeshFormat = Literal["obj", "stl", "ply", "glb", "off"]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ObjectInfo(Strict):
    object_id: str = Field(description="content hash of the processed geometry (16 hex digits)")
    name: str
    bounds: list[list[float]] = Field(description="axis-aligned bounds [[xmin,ymin,zmin],[xmax,ymax,zmax]] in metres")
    volume: float = Field(description="enclosed volume [m^3]")
    repaired: bool = Field(description="the surface had to be rebuilt into a closed solid")


class GridRequest(Strict):
    step: float = Field(0.005, ge=MIN_STEP, le=MAX_STEP, description="lattice spacing [m]")
    so3_level: int = Field(3, ge=0, le=MAX_LEVEL, description="Hopf SO(3) grid level L: 72 * 8^L orientations")
    gripper: Literal["franka_panda"] = "franka_panda"


class JobRequest(Strict):
    object_id: str = Field(pattern=OBJECT_ID, description="id returned by POST /v1/objects")
    grid: GridRequest = Field(default_factory=GridRequest)
    chunk_size: int = Field(1 << 17, ge=MIN_CHUNK, le=MAX_CHUNK, description="grasp ids (poses) per chunk")
    simulation: dict[str, Any] | None = Field(
        None, description="MuJoCo simulation spec (graspgrid.simulation.SimulationSpec fields); null: filter only"
    )
    include_rejected: bool = Field(False, description="also write collision/empty poses (default: feasible only)")

    @field_validator("simulation")
    @classmethod
    def _small(cls, v):
        if v is not None and len(v) > 64:
            raise ValueError("simulation spec has more than 64 fields")
        return v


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


class JobStatus(Strict):
    job_id: str
    state: JobState
    object_id: str
    grid_hash: str
    spec: dict[str, Any]
    cancel_requested: bool
    created_at: float = Field(description="unix time [s]")
    started_at: float | None
    finished_at: float | None
    chunks: ChunkCounts
    poses: PoseCounts
    rows: int = Field(description="rows in the results dataset")
    throughput: float = Field(description="poses per second since the job started")
    eta_s: float | None = Field(description="estimated seconds to finish at the current throughput")
    attempts: dict[str, int]
    error: str | None
    errors: list[ChunkError]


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
