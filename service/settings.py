"""Controller settings, from ``GRASPGRID_*`` environment variables (pydantic-settings).

Fails fast: without ``GRASPGRID_TOKEN`` the controller refuses to start unless
``GRASPGRID_DEV_MODE=1`` (then every route is open: use it on loopback only).
"""

from __future__ import annotations

from pydantic import AliasChoices, Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

MiB = 1 << 20


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GRASPGRID_", extra="ignore")

    token: SecretStr | None = Field(None, description="bearer token clients must send (>= 16 characters)")
    dev_mode: bool = Field(False, description="allow starting without a token (local development only)")
    store: str = Field("results", description="results store: a directory or a pyarrow.fs URI such as s3://bucket/prefix")
    ledger: str = Field("graspgrid-ledger.sqlite", description="path of the SQLite job ledger")
    ray_address: str | None = Field(
        None,
        validation_alias=AliasChoices("GRASPGRID_RAY_ADDRESS", "RAY_ADDRESS"),
        description="join this Ray cluster; unset: start an embedded local Ray",
    )
    local_workers: int = Field(2, ge=1, le=256, description="CPUs (= concurrent chunk tasks) of the embedded Ray")
    node_ip: str = Field(
        "127.0.0.1",
        description="node IP of the embedded Ray: 127.0.0.1 keeps every Ray port on loopback; another address is used as given "
        "(Ray then listens on every interface: fence it)",
    )
    max_in_flight: int = Field(0, ge=0, le=100_000, description="chunk tasks in flight at most (0: 2 x cluster CPUs)")
    max_retries: int = Field(4, ge=0, le=100, description="Ray retries per chunk task (worker death, RetryableError)")
    max_submissions: int = Field(3, ge=1, le=100, description="controller resubmissions of a chunk after Ray gave up")
    max_body_bytes: int = Field(64 * MiB, ge=1024, le=4096 * MiB, description="largest request body [bytes]; larger: 413")
    body_timeout_s: float = Field(
        30.0, gt=0, le=3600, description="longest time a request body may take to arrive [s]; slower or stalled: 408"
    )
    max_gripper_bytes: int = Field(
        16 * MiB, ge=1024, le=1024 * MiB, description="largest gripper upload, the file and its meshes together [bytes]; larger: 413"
    )
    # 2e10: five times the largest paper-resolution grid (5 mm / L = 3 on a YCB object, ~3.7e9 poses),
    # room for a 5 mm / L = 4 grid of a mid-sized object; a 5 mm / L = 5 grid (~3e10 on a 10 cm box)
    # is refused until the operator raises it.
    max_grasp_set_bytes: int = Field(
        32 * MiB, ge=1024, le=4096 * MiB, description="largest grasp set upload (POST /v1/grasp-sets) [bytes]; larger: 413"
    )
    max_grasp_set_grasps: int = Field(
        250_000, ge=1, le=10_000_000, description="most grasps in one uploaded grasp set; more: 422 (checked before the rows are parsed)"
    )
    max_job_poses: int = Field(20_000_000_000, ge=1, le=10**12, description="largest grid a job may have [poses]; larger: 422")
    confirm_poses: int = Field(
        50_000_000,
        ge=1,
        le=10**12,
        description='a job whose grid has more poses needs "confirm": true (POST /v1/plans tells the size first); without it: 422',
    )
    confirm_cpu_hours: float = Field(
        100.0,
        ge=0,
        le=1e9,
        description='a job the planner (POST /v1/plans?budget_s) estimated at more CPU-hours needs "confirm": true too; without it: 422',
    )
    max_plan_budget_s: float = Field(
        30.0, ge=0, le=600, description="largest POST /v1/plans?budget_s (CPU-seconds of sampling per plan, under the CPU slots)"
    )
    max_active_jobs: int = Field(16, ge=1, le=100_000, description="jobs + evaluations queued or running at once; more: 429")
    max_cpu_requests: int = Field(
        2,
        ge=1,
        le=256,
        description="requests doing CPU-heavy work (mesh upload, evaluation planning) at once, each on a worker thread; others wait",
    )
    cpu_wait_s: float = Field(30.0, ge=0, le=3600, description="longest wait for a free CPU slot [s]; longer: 429")
    max_evaluation_samples: int = Field(10_000_000, ge=1, le=10_000_000, description="largest sample budget n an evaluation may ask for")
    max_grasp_n: int = Field(100_000, ge=1, le=100_000, description="most held grasps n a grasp job (POST /v1/grasp-jobs) may ask for")
    max_grasp_budget_s: float = Field(
        3600.0, gt=0, le=7 * 24 * 3600, description="largest budget_s of a grasp job [CPU-seconds of the workers]; larger: 422"
    )
    grasp_search: int = Field(
        5_000, ge=1, le=10_000_000, description="candidates per explorer of a grasp job's first feasible-grasp search; none found: 422"
    )
    public_docs: bool = Field(False, description="serve /docs and /openapi.json without the token")
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)

    @model_validator(mode="after")
    def _token_required(self) -> Settings:
        if self.token is None or not self.token.get_secret_value():
            if not self.dev_mode:
                raise ValueError(
                    "GRASPGRID_TOKEN is not set: refusing to start without authentication "
                    "(set GRASPGRID_TOKEN, or GRASPGRID_DEV_MODE=1 for local development)"
                )
            self.token = None
        elif len(self.token.get_secret_value()) < 16:
            raise ValueError("GRASPGRID_TOKEN must be at least 16 characters")
        return self
