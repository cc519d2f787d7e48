"""The FastAPI application: ``create_app(settings)``; ``serve(settings)`` runs it with uvicorn.

Every request first passes :class:`~service.middleware.RequestGate` (token checked from the
headers before the body is read; body size and time bounded; one JSON rule: finite numbers,
bounded nesting). Routes (OpenAPI at ``/openapi.json``, needing the token unless
``GRASPGRID_PUBLIC_DOCS``; the API page at ``/docs``, vendored Swagger UI that fetches the
schema with the dashboard's token): ``GET /healthz`` (liveness),
``GET /readyz`` (ledger, store, Ray and dispatch loop ready), and under ``/v1`` (bearer
token required) objects, grippers, jobs, sampler evaluations, grasp sets and benchmarks (:mod:`service.routes_objects`,
:mod:`service.routes_grippers`, :mod:`service.routes_jobs`, :mod:`service.routes_evaluations`,
:mod:`service.routes_grasp_sets`, :mod:`service.routes_benchmarks`).
Error mapping: a core :class:`~graspgrid.errors.DeterministicError` (bad mesh, spec out of
bounds) is 422 with its message; an unknown object or job 404; a reference job not finished yet 409; a reused Idempotency-Key
with another body 409; a :class:`~graspgrid.errors.RetryableError` 503; a body over the
limit 413. Operator limits (:mod:`service.settings`) answer with the setting that raises them:
a grid over ``GRASPGRID_MAX_JOB_POSES`` 422; ``GRASPGRID_MAX_ACTIVE_JOBS`` jobs already queued
or running, or every CPU slot (``GRASPGRID_MAX_CPU_REQUESTS``) busy for ``GRASPGRID_CPU_WAIT_S``,
429 with ``Retry-After``.
"""

from __future__ import annotations

import json
import logging
from contextlib import asynccontextmanager

import ray
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse

from graspgrid.errors import DeterministicError, RetryableError
from scheduler.evaluations import ReferenceNotReadyError, UnknownJobError
from scheduler.jobs import (
    ConfirmationRequiredError,
    CostConfirmationRequiredError,
    IdempotencyConflictError,
    JobTooLargeError,
    UnknownObjectError,
)
from scheduler.ledger import ActiveJobLimitError

from . import (
    routes_benchmarks,
    routes_evaluations,
    routes_export,
    routes_grasp_jobs,
    routes_grasp_sets,
    routes_grippers,
    routes_jobs,
    routes_objects,
    routes_plans,
    routes_selection,
    routes_ui,
)
from .deps import Authorized, ControllerDep
from .middleware import RequestGate
from .models import Health
from .routes_ui import SECURITY_HEADERS, UI_DIR
from .runtime import Controller
from .settings import Settings

log = logging.getLogger("graspgrid.service")


def create_app(settings: Settings | None = None, controller: Controller | None = None) -> FastAPI:
    settings = settings or Settings()
    controller = controller or Controller(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if controller.scheduler is None:
            controller.start()
        yield
        controller.stop()

    app = FastAPI(
        title="graspgrid controller",
        version="1",
        summary="Dense SE(3) grasp grids (A Billion Ways to Grasp) as a distributed job service",
        description="Upload a mesh, submit a grid job, poll it, read its Parquet results. Lengths in metres, "
        "angles in radians, quaternions (w, x, y, z). Every /v1 route needs `Authorization: Bearer <token>`.",
        lifespan=lifespan,
        openapi_url="/openapi.json" if settings.public_docs else None,
        docs_url=None,  # our own page below: vendored Swagger UI, no CDN
        redoc_url=None,
    )
    app.state.controller = controller
    token = settings.token.get_secret_value() if settings.token is not None else None
    public = ("/healthz", "/readyz", "/ui", "/docs") + (("/openapi.json",) if settings.public_docs else ())
    app.add_middleware(
        RequestGate,
        token=token,
        max_bytes=settings.max_body_bytes,
        body_timeout_s=settings.body_timeout_s,
        protected=lambda path: not path.startswith(public),
    )
    app.include_router(routes_objects.router)
    app.include_router(routes_grippers.router)
    app.include_router(routes_jobs.router)
    app.include_router(routes_plans.router)
    app.include_router(routes_evaluations.router)
    app.include_router(routes_grasp_sets.router)
    app.include_router(routes_benchmarks.router)
    app.include_router(routes_export.router)
    app.include_router(routes_selection.router)
    app.include_router(routes_grasp_jobs.router)
    routes_ui.install(app)  # the dashboard at /ui and its viewer data routes

    if not settings.public_docs:  # the schema needs the token too

        @app.get("/openapi.json", include_in_schema=False, dependencies=[Authorized])
        def openapi_json():
            return JSONResponse(app.openapi())

    @app.get("/docs", include_in_schema=False)
    def docs():
        """The API page: a static shell (vendored Swagger UI) that fetches /openapi.json with the tab's token."""
        return FileResponse(UI_DIR / "api-docs.html", media_type="text/html", headers=SECURITY_HEADERS)

    @app.get("/healthz", response_model=Health, tags=["health"])
    def healthz() -> Health:
        """Liveness: the process answers."""
        return Health(status="ok")

    @app.get("/readyz", response_model=Health, tags=["health"], responses={503: {"model": Health}})
    def readyz(c: ControllerDep):
        """Readiness: ledger, results store, Ray and the dispatch loop all usable."""
        checks = {"ledger": False, "store": False, "ray": False, "dispatch": False}
        try:
            checks["ledger"] = bool(c.ledger and c.ledger.ping())
            checks["store"] = bool(c.store and c.store.fs.get_file_info(c.store.root) is not None)
            checks["ray"] = ray.is_initialized()
            checks["dispatch"] = bool(c.scheduler and c.scheduler.alive)
        except Exception as e:  # readiness must answer, never raise
            log.warning("readiness check failed: %s", e)
        ok = all(checks.values())
        body = Health(status="ready" if ok else "not ready", checks=checks)
        return JSONResponse(body.model_dump(), status_code=200 if ok else 503)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        return JSONResponse({"detail": [_error_entry(e) for e in exc.errors()]}, status_code=422)

    @app.exception_handler(UnknownObjectError)
    @app.exception_handler(UnknownJobError)
    async def _unknown(request: Request, exc: Exception):
        return JSONResponse({"detail": str(exc)}, status_code=404)

    @app.exception_handler(ReferenceNotReadyError)
    async def _not_ready(request: Request, exc: ReferenceNotReadyError):
        return JSONResponse({"detail": str(exc)}, status_code=409, headers={"Retry-After": "30"})

    @app.exception_handler(IdempotencyConflictError)
    async def _conflict(request: Request, exc: IdempotencyConflictError):
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(ConfirmationRequiredError)
    async def _confirm(request: Request, exc: ConfirmationRequiredError):
        body = {"detail": f"{type(exc).__name__}: {exc}", "poses": exc.poses, "confirm_poses": exc.threshold}
        if isinstance(exc, CostConfirmationRequiredError):
            body.update(estimated_cpu_hours=float(f"{exc.cpu_hours:.4g}"), confirm_cpu_hours=exc.cpu_hours_threshold)
        return JSONResponse(body, status_code=422)

    @app.exception_handler(JobTooLargeError)
    async def _too_large(request: Request, exc: JobTooLargeError):
        return JSONResponse(
            {
                "detail": f"{type(exc).__name__}: {exc} (GRASPGRID_MAX_JOB_POSES): use a coarser step "
                "or a lower so3_level, or ask the operator to raise GRASPGRID_MAX_JOB_POSES"
            },
            status_code=422,
        )

    @app.exception_handler(ActiveJobLimitError)
    async def _too_many(request: Request, exc: ActiveJobLimitError):
        return JSONResponse(
            {
                "detail": f"{type(exc).__name__}: {exc} (GRASPGRID_MAX_ACTIVE_JOBS): retry once one has "
                "finished, or ask the operator to raise GRASPGRID_MAX_ACTIVE_JOBS"
            },
            status_code=429,
            headers={"Retry-After": "30"},
        )

    @app.exception_handler(DeterministicError)
    async def _bad_input(request: Request, exc: DeterministicError):
        return JSONResponse({"detail": f"{type(exc).__name__}: {exc}"}, status_code=422)

    @app.exception_handler(RetryableError)
    async def _transient(request: Request, exc: RetryableError):
        return JSONResponse({"detail": f"{type(exc).__name__}: {exc}"}, status_code=503, headers={"Retry-After": "5"})

    return app


def _error_entry(e: dict) -> dict:
    """One validation error as JSON: where, what, and the offending input only if it is small and serialisable.

    The default handler echoes the input whatever it is; a NaN or an infinity in it made the
    error response itself fail (500), and a huge input made it huge.
    """
    out = {"type": e.get("type"), "loc": list(e.get("loc", ())), "msg": str(e.get("msg", ""))}
    try:
        text = json.dumps(e.get("input"), allow_nan=False)
        if len(text) <= 256:
            out["input"] = e.get("input")
    except (TypeError, ValueError):
        pass
    return out


def serve(settings: Settings | None = None) -> None:
    """Run the controller with uvicorn until interrupted."""
    import uvicorn

    settings = settings or Settings()
    controller = Controller(settings)
    controller.claim_ledger()  # refuse to start (LedgerLockedError, naming the holder's pid) before binding the port
    app = create_app(settings, controller)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="info", access_log=False, timeout_graceful_shutdown=10)
