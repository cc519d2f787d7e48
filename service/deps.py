"""FastAPI dependencies, as ``Annotated`` aliases: the controller's parts and bearer-token auth.

They are ``async`` because they never block: FastAPI would otherwise run each one on a worker
thread, a thread hand-off per dependency per request.
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from graspgrid.grippers.resolver import GripperResolver
from graspgrid.io.results_store import ResultsStore
from scheduler.dispatch import Scheduler
from scheduler.ledger import Ledger

from .cost_memo import CostMemo
from .cpu_slots import CpuSlots
from .runtime import Controller
from .settings import Settings

_bearer = HTTPBearer(auto_error=False, description="the controller's token (GRASPGRID_TOKEN)")


async def get_controller(request: Request) -> Controller:
    return request.app.state.controller


async def get_settings(request: Request) -> Settings:
    return request.app.state.controller.settings


async def get_ledger(c: Annotated[Controller, Depends(get_controller)]) -> Ledger:
    return c.ledger


async def get_store(c: Annotated[Controller, Depends(get_controller)]) -> ResultsStore:
    return c.store


async def get_grippers(c: Annotated[Controller, Depends(get_controller)]) -> GripperResolver:
    return c.grippers


async def get_scheduler(c: Annotated[Controller, Depends(get_controller)]) -> Scheduler:
    return c.scheduler


async def get_cpu_slots(c: Annotated[Controller, Depends(get_controller)]) -> CpuSlots:
    return c.cpu


async def get_costs(c: Annotated[Controller, Depends(get_controller)]) -> CostMemo:
    return c.costs


async def require_token(
    settings: Annotated[Settings, Depends(get_settings)],
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """401 unless the request carries ``Authorization: Bearer <token>`` (compared in constant time)."""
    if settings.token is None:  # dev mode
        return
    expected = settings.token.get_secret_value().encode()
    given = creds.credentials.encode() if creds is not None and creds.scheme.lower() == "bearer" else b""
    if not hmac.compare_digest(given, expected):
        raise HTTPException(401, "missing or wrong bearer token", headers={"WWW-Authenticate": "Bearer"})


ControllerDep = Annotated[Controller, Depends(get_controller)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
LedgerDep = Annotated[Ledger, Depends(get_ledger)]
StoreDep = Annotated[ResultsStore, Depends(get_store)]
GrippersDep = Annotated[GripperResolver, Depends(get_grippers)]
SchedulerDep = Annotated[Scheduler, Depends(get_scheduler)]
CpuSlotsDep = Annotated[CpuSlots, Depends(get_cpu_slots)]
CostMemoDep = Annotated[CostMemo, Depends(get_costs)]
Authorized = Depends(require_token)
IdempotencyKey = Annotated[
    str | None,
    Header(min_length=1, max_length=128, pattern=r"^[!-~]+$", description="retrying with the same key returns the first submission"),
]
