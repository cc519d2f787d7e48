"""Typed rows the ledger hands out: frozen dataclasses, read by attribute (``row.state``, ``row.kind``).

They are not Mappings: :meth:`_Row.as_dict` gives a plain dict where one is needed (JSON output).
Units as in :mod:`scheduler.ledger`: times are unix seconds, counts are poses, chunks or rows.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any


class _Row:
    """What every row shares: its field names, a dict copy, and construction from a SQL row's columns."""

    @classmethod
    def _names(cls) -> tuple[str, ...]:
        names = cls.__dict__.get("_field_names")
        if names is None:
            names = tuple(f.name for f in fields(cls))
            cls._field_names = names
        return names

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self._names()}

    @classmethod
    def _from(cls, values: Mapping[str, Any]):
        # Columns the row does not know (a newer schema) are left out rather than failing.
        return cls(**{k: values[k] for k in cls._names() if k in values})


@dataclass(frozen=True, eq=True)
class JobRow(_Row):
    """One ``jobs`` row; ``spec`` is the decoded JSON job spec."""

    job_id: str
    object_id: str
    spec: dict
    grid_hash: str
    num_chunks: int
    total_poses: int
    state: str
    created_at: float
    idempotency_key: str | None = None
    request_hash: str | None = None
    next_chunk: int = 0
    cancel_requested: bool = False
    chunks_done: int = 0
    chunks_failed: int = 0
    poses_done: int = 0
    feasible: int = 0
    empty: int = 0
    collision: int = 0
    simulated: int = 0
    sim_succeeded: int = 0
    rows: int = 0
    started_at: float | None = None
    finished_at: float | None = None
    error: str | None = None
    manifest_at: float | None = None
    kind: str = "grid"
    gated: bool = False

    @classmethod
    def from_sql(cls, r: sqlite3.Row) -> JobRow:
        d = dict(r)
        d["spec"] = json.loads(d["spec"])
        d["cancel_requested"] = bool(d["cancel_requested"])
        d["gated"] = bool(d.get("gated", 0))
        return cls._from(d)


@dataclass(frozen=True, eq=True)
class ChunkRow(_Row):
    """One ``chunks`` row; ``manifest`` is the decoded manifest entry once committed."""

    job_id: str
    chunk: int
    state: str
    updated_at: float
    submissions: int = 0
    attempts: int = 0
    error: str | None = None
    relpath: str | None = None
    sha256: str | None = None
    bytes: int | None = None
    rows: int | None = None
    manifest: dict | None = None

    @classmethod
    def from_sql(cls, r: sqlite3.Row) -> ChunkRow:
        d = dict(r)
        d["manifest"] = json.loads(d["manifest"]) if d.get("manifest") else None
        return cls._from(d)


@dataclass(frozen=True, eq=True)
class ChunkErrorRow(_Row):
    """A chunk that recorded an error (failed, or retried after one)."""

    chunk: int
    state: str
    attempts: int
    error: str | None


@dataclass(frozen=True, eq=True)
class AttemptStats(_Row):
    """Executions of a job's dispatched chunks: attempts (incl. Ray's retries), controller submissions."""

    attempts: int = 0
    submissions: int = 0
    max_attempts: int = 0
    chunks_retried: int = 0


@dataclass(frozen=True, eq=True)
class ChunkSummary:
    """What a job's status shows about its chunks: attempt counts and the first recorded errors."""

    attempts: AttemptStats
    errors: tuple[ChunkErrorRow, ...]
