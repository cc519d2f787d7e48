"""workers/cache.py: the per-process LRU cache of processors and evaluation contexts."""

from __future__ import annotations

import threading

from workers.cache import ProcessCache


def test_least_recently_used_is_evicted_and_closed():
    closed: list[str] = []
    cache: ProcessCache[str] = ProcessCache(2, close=closed.append)
    assert cache.get("a", lambda: "A") == "A" and cache.get("b", lambda: "B") == "B"
    assert cache.get("a", lambda: "rebuilt") == "A"  # a hit: "a" is now the most recently used
    assert cache.get("c", lambda: "C") == "C" and closed == ["B"]  # "b" was the least recently used
    assert cache.builds == 3
    assert cache.get("b", lambda: "B2") == "B2" and closed == ["B", "A"]
    cache.clear()
    assert cache.get("c", lambda: "C2") == "C2" and closed == ["B", "A"]  # clear() drops without closing


def test_a_build_runs_outside_the_lock():
    cache: ProcessCache[int] = ProcessCache(4)
    started, release = threading.Event(), threading.Event()

    def slow() -> int:
        started.set()
        release.wait(10)
        return 1

    t = threading.Thread(target=cache.get, args=("slow", slow))
    t.start()
    assert started.wait(10)
    assert cache.get("fast", lambda: 2) == 2  # not blocked by the build in progress
    release.set()
    t.join(10)
    assert cache.get("slow", lambda: 3) == 1
