"""The client's exceptions: :class:`ApiError` (a non-2xx response: ``status``, ``reason``, ``detail``, ``headers``,
``body``), one subclass per status the API sends (:data:`BY_STATUS`), and :class:`JobFailed` for a waited-for job
that ended failed or cancelled."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from graspgrid.client.models import Benchmark, Evaluation, Job


class ApiError(Exception):
    """A non-2xx response: ``status`` (HTTP), ``reason`` (the API's detail as one line), ``detail`` (as sent)."""

    def __init__(self, status: int, reason: str, detail: Any = None, headers: Mapping[str, str] | None = None, body: Any = None):
        super().__init__(f"HTTP {status}: {reason}")
        self.status = status
        self.reason = reason
        self.detail = detail
        self.headers = dict(headers or {})
        self.body = body  # the whole JSON response (a grasp-set 422 adds "field" and "row")


class BadRequest(ApiError):
    """400: the request could not be read."""


class Unauthorized(ApiError):
    """401: missing or wrong bearer token."""


class NotFound(ApiError):
    """404: unknown object, job, evaluation, gripper, grasp set or chunk (or not there yet)."""


class Conflict(ApiError):
    """409: the job has not finished (or already has), a reference not ready, an Idempotency-Key reused."""


class TooLarge(ApiError):
    """413: the upload is over the service's size limit."""


class Unprocessable(ApiError):
    """422: the request is well-formed but wrong: a field out of bounds, a bad mesh or grasp file (the field named)."""

    @property
    def field(self) -> str | None:
        """The grasp file's field at fault (grasp-set uploads), else None."""
        return self.body.get("field") if isinstance(self.body, dict) else None

    @property
    def row(self) -> int | None:
        """The grasp's row at fault (grasp-set uploads), else None."""
        return self.body.get("row") if isinstance(self.body, dict) else None


class _RetryLater(ApiError):
    @property
    def retry_after(self) -> float | None:
        """Seconds the service asked to wait (``Retry-After``), or None."""
        v = self.headers.get("retry-after")
        try:
            return float(v) if v is not None else None
        except ValueError:
            return None


class TooManyRequests(_RetryLater):
    """429: too many active jobs, or every CPU slot busy."""


class Unavailable(_RetryLater):
    """503: a transient failure (store, Ray); retry."""


class ServerError(ApiError):
    """Any other 5xx."""


BY_STATUS: dict[int, type[ApiError]] = {
    400: BadRequest,
    401: Unauthorized,
    404: NotFound,
    409: Conflict,
    413: TooLarge,
    422: Unprocessable,
    429: TooManyRequests,
    503: Unavailable,
}


class JobFailed(Exception):
    """A waited-for job ended ``failed`` or ``cancelled``; ``job`` is its final status."""

    def __init__(self, job: Job | Evaluation | Benchmark):
        super().__init__(f"{job.id} {job.state}: {job.error or 'no error recorded'}")
        self.job = job
