"""A bound on the request handlers doing CPU-heavy work (mesh repair, evaluation planning).

Such work runs on a worker thread, never on the event loop, so health checks and polls
stay prompt while it runs; at most ``slots`` of them run at once. A request that finds
every slot taken waits (first come, first served) up to ``wait_s`` seconds, then gets
429 with ``Retry-After``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import anyio
import anyio.to_thread
from fastapi import HTTPException

T = TypeVar("T")


class CpuSlots:
    """``await slots.run(fn, *args, **kw)``: ``fn`` on a worker thread, at most ``slots`` at once."""

    def __init__(self, slots: int, wait_s: float, retry_after_s: int = 5):
        self.slots = int(slots)
        self.wait_s = float(wait_s)
        self.retry_after_s = int(retry_after_s)
        self._limiter: anyio.CapacityLimiter | None = None  # made on the serving event loop, at first use
        self.busy = 0

    async def run(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        if self._limiter is None:
            self._limiter = anyio.CapacityLimiter(self.slots)
        limiter = self._limiter
        try:
            limiter.acquire_nowait()
        except anyio.WouldBlock:
            try:
                with anyio.fail_after(self.wait_s):
                    await limiter.acquire()
            except TimeoutError:
                raise HTTPException(
                    429,
                    (
                        f"all {self.slots} CPU slots of this controller stayed busy for {self.wait_s:g} s (mesh uploads, "
                        "evaluation planning): retry later; the operator sets the slots with GRASPGRID_MAX_CPU_REQUESTS "
                        "and the wait with GRASPGRID_CPU_WAIT_S"
                    ),
                    headers={"Retry-After": str(self.retry_after_s)},
                ) from None
        self.busy += 1
        try:
            return await anyio.to_thread.run_sync(functools.partial(fn, *args, **kwargs))
        finally:
            self.busy -= 1
            limiter.release()
