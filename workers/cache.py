"""A small per-process LRU cache of expensive per-object things (collision models, MuJoCo models).

Ray reuses worker processes between tasks, so what a task builds for an object (FCL
BVH, KD-trees, grid plan, compiled MuJoCo model and its rollout threads) pays across
the chunks of a job when kept here. Evicted values are closed (``close(value)``), which
frees a simulator's threads.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from typing import Any, Generic, TypeVar

from cachetools import LRUCache

V = TypeVar("V")
_MISSING: Any = object()


class _ClosingLRU(LRUCache):
    """An LRU cache that hands each value it evicts to ``close``."""

    def __init__(self, maxsize: int, close: Callable[[Any], None] | None):
        super().__init__(maxsize)
        self._close = close

    def popitem(self):
        key, value = super().popitem()
        if self._close is not None:
            self._close(value)
        return key, value


class ProcessCache(Generic[V]):
    """``get(key, build)``: the cached value, or ``build()`` stored under ``key`` (least recently used evicted)."""

    def __init__(self, maxsize: int, close: Callable[[V], None] | None = None):
        self.maxsize = int(maxsize)
        self._lock = threading.Lock()  # cachetools' caches are not thread-safe: every access holds it
        self._items: LRUCache = _ClosingLRU(self.maxsize, close)
        self.builds = 0

    def get(self, key: Hashable, build: Callable[[], V]) -> V:
        with self._lock:
            value = self._items.get(key, _MISSING)  # a hit becomes the most recently used
        if value is not _MISSING:
            return value
        value = build()  # outside the lock: building can take seconds
        with self._lock:
            self._items[key] = value  # evicts (and closes) the least recently used past maxsize
            self.builds += 1
        return value

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
