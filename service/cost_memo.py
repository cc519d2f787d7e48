"""The planner's cost estimates, remembered per job spec so a submission can be held to them.

``POST /v1/plans?budget_s=S`` samples the grid for S CPU-seconds (:mod:`graspgrid.planner`) and
estimates the job's CPU-seconds. Doing that again on every ``POST /v1/jobs`` would cost each
submission those seconds, so the controller keeps the estimates it has made (for an hour, keyed by
the job spec's request hash: the same object, grid, gripper and simulation) and a submission whose
spec has one is held to ``GRASPGRID_CONFIRM_CPU_HOURS`` as well as to ``GRASPGRID_CONFIRM_POSES``.
A spec nobody planned is held to the pose count alone (exact and free). The dashboard's submit form
always plans first, so its submissions always have an estimate.
"""

from __future__ import annotations

import threading

from cachetools import TTLCache

ESTIMATE_TTL_S = 3600.0  # an estimate is a property of the spec, not of the cluster: an hour is safe
MAX_ESTIMATES = 4096


def estimated_cpu_hours(estimate: dict) -> float:
    """CPU-hours of a planner estimate: filtering plus simulation over the whole grid (decomposition is per worker)."""
    cpu = estimate.get("cpu_seconds") or {}
    return (float(cpu.get("filter", 0.0)) + float(cpu.get("simulation", 0.0))) / 3600.0


class CostMemo:
    """request hash -> (poses, estimated CPU-hours), for :data:`ESTIMATE_TTL_S` (thread-safe: plans run on worker threads)."""

    def __init__(self, ttl_s: float = ESTIMATE_TTL_S, maxsize: int = MAX_ESTIMATES):
        self._lock = threading.Lock()
        self._hours: TTLCache[str, tuple[int, float]] = TTLCache(maxsize=maxsize, ttl=ttl_s)

    def put(self, request_hash: str, poses: int, cpu_hours: float) -> None:
        with self._lock:
            self._hours[request_hash] = (int(poses), float(cpu_hours))

    def get(self, request_hash: str) -> tuple[int, float] | None:
        with self._lock:
            return self._hours.get(request_hash)
