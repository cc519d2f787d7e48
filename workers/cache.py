"""A small per-process LRU cache of expensive per-object things (collision models, MuJoCo models).

Ray reuses worker processes between tasks, so what a task builds for an object (FCL
BVH, KD-trees, grid plan, compiled MuJoCo model and its rollout threads) pays across
the chunks of a job when kept here. Evicted values are closed (``close(value)``), which
frees a simulator's threads.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class ProcessCache(Generic[V]):
    """``get(key, build)``: the cached value, or ``build()`` stored under ``key`` (least recently used evicted)."""

    def __init__(self, maxsize: int, close: Callable[[V], None] | None = None):
        self.maxsize = int(maxsize)
        self._close = close
        self._lock = threading.Lock()
        self._items: OrderedDict[Hashable, V] = OrderedDict()
        self.builds = 0

    def get(self, key: Hashable, build: Callable[[], V]) -> V:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = build()  # outside the lock: building can take seconds
        with self._lock:
            self._items[key] = value
            self.builds += 1
            while len(self._items) > self.maxsize:
                _, old = self._items.popitem(last=False)
                if self._close is not None:
                    self._close(old)
        return value

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
