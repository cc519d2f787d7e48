"""A Python client of the graspgrid REST API (``/v1``), on httpx: typed results, the API's 4xx reasons as exceptions.

    from graspgrid.client import Client

    with Client("http://127.0.0.1:8000", token="...") as c:
        obj = c.upload_object(Path("mug.ply").read_bytes(), "ply", name="mug")
        job = c.wait(c.submit_job(obj.object_id, step=0.01, so3_level=2).job_id)  # a progress bar on a terminal
        files = c.download_results(job.job_id, "results/")  # the job's Parquet chunk files, checked against the manifest
        h5 = c.export(job.job_id, "acronym")                # bytes of the ACRONYM .h5
        gs = c.upload_grasp_set(Path("my_grasps.npz").read_bytes(), name="mine")
        bench = c.wait(c.score(job.job_id, gs.id).id)

Results are frozen dataclasses (:class:`ObjectInfo`, :class:`Job`, :class:`Evaluation`, ...) holding the fields
used most and the whole response as ``raw``. Errors: every non-2xx response raises an :class:`ApiError`
(``status``, ``reason``: the API's ``detail`` as one line, ``detail``: as sent), of the subclass for its status:
:class:`BadRequest` 400, :class:`Unauthorized` 401, :class:`NotFound` 404, :class:`Conflict` 409, :class:`TooLarge`
413, :class:`Unprocessable` 422, :class:`TooManyRequests` 429 and :class:`Unavailable` 503 (both with
``retry_after`` [s]), :class:`ServerError` other 5xx. :meth:`Client.wait` raises :class:`JobFailed` when a job ends
failed or cancelled (``raise_on_failure=False`` returns it instead).

This is an adapter like ``cli/``: nothing in the core imports it; it needs the ``client`` extra (httpx; rich for
the progress bar, else plain lines on stderr).

Modules: :mod:`~graspgrid.client.client` (the :class:`Client`), :mod:`~graspgrid.client.models` (its results),
:mod:`~graspgrid.client.errors` (its exceptions), :mod:`~graspgrid.client.http` (status -> exception, request
bodies), :mod:`~graspgrid.client.progress` (what :meth:`Client.wait` shows).
"""

from __future__ import annotations

try:
    import httpx  # noqa: F401  # every module of the client needs it: say which extra is missing, once, here
except ModuleNotFoundError as e:  # pragma: no cover - the extra is missing
    raise ModuleNotFoundError("graspgrid.client needs httpx: pip install 'graspgrid[client]'", name="httpx") from e

from graspgrid.client.client import MESH_FORMATS, Client
from graspgrid.client.errors import (
    ApiError,
    BadRequest,
    Conflict,
    JobFailed,
    NotFound,
    ServerError,
    TooLarge,
    TooManyRequests,
    Unauthorized,
    Unavailable,
    Unprocessable,
)
from graspgrid.client.http import raise_for_status
from graspgrid.client.models import TERMINAL, Benchmark, Evaluation, GraspSetInfo, GripperInfo, Job, Manifest, ObjectInfo, Plan

__all__ = [
    "MESH_FORMATS",
    "TERMINAL",
    "ApiError",
    "BadRequest",
    "Benchmark",
    "Client",
    "Conflict",
    "Evaluation",
    "GraspSetInfo",
    "GripperInfo",
    "Job",
    "JobFailed",
    "Manifest",
    "NotFound",
    "ObjectInfo",
    "Plan",
    "ServerError",
    "TooLarge",
    "TooManyRequests",
    "Unauthorized",
    "Unavailable",
    "Unprocessable",
    "raise_for_status",
]
