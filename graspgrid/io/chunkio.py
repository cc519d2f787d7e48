"""Chunk files: one Parquet file per chunk, written atomically, at a path derived from
(object id, grid-spec hash, chunk number).

Layout (Hive-style, so ``pyarrow.dataset``, DuckDB and pandas read a whole results
directory as one dataset with ``object_id`` and ``grid_hash`` partition columns)::

    <root>/object_id=<object id>/grid_hash=<grid-spec hash>/chunk-<k, 8 digits>.parquet

Schema (:data:`CHUNK_SCHEMA`; units and frames in each field's metadata):

==========================================  =========  ===========================================
column                                      type       meaning
==========================================  =========  ===========================================
grasp_id                                    int64      id in the object's grid (see graspgrid.geometry.grid)
orientation_index                           int32      index into the SO(3) Hopf grid
position_x, position_y, position_z          float64    hand origin in the object frame [m]
quat_w, quat_x, quat_y, quat_z              float64    hand orientation in the object frame
outcome                                     string     feasible / empty / collision
sim_status                                  string     ok / unstable; null until simulated
object_in_gripper                           bool       object still between the fingers at the end
object_motion_during_closing_linear         float64    ∫|v| dt of the object rel. to the hand [m]
object_motion_during_closing_angular        float64    ∫|ω| dt [rad]
object_motion_during_shaking_linear         float64    [m]
object_motion_during_shaking_angular        float64    [rad]
final_opening                               float64    distance between the pads at the end [m]
sim_unstable_reason                         string     why an unstable grasp is unstable; else null
==========================================  =========  ===========================================

Schema versions: 2 added ``sim_unstable_reason`` (the last column). :func:`read_chunk`
reads version 1 files too and gives them that column, all null.

Hand frame: ACRONYM convention (origin at the hand base, approach +z, fingers
along ±x); quaternions (w, x, y, z). By default only ``feasible`` rows are
written (0.1–5 % of a grid); the others are implied by the chunk's id range and
counted in the file metadata. ``include_rejected=True`` writes every pose.

Atomicity and idempotency: a chunk is written to a hidden temporary file in the
target directory, fsynced, and renamed over the final path (``os.replace``), so a
reader sees either no file, the old file, or the complete new file, never a
partial one; and since the path is a function of the chunk, re-running a chunk
replaces its file rather than adding rows. Dataset readers skip the hidden
temporaries (pyarrow ignores names starting with ``.``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from graspgrid.errors import ChunkFileError
from graspgrid.filtering.exact import OUTCOME_NAMES, Outcome, outcome_counts
from graspgrid.geometry.grid import Chunk, GridSpec
from graspgrid.io.atomicfile import write_parquet_atomic

CHUNK_SCHEMA_VERSION = 2
READABLE_SCHEMA_VERSIONS = (1, 2)
META_PREFIX = b"graspgrid."
HAND_FRAME = "ACRONYM hand frame: origin at the hand base, approach +z, fingers along +/-x; pose of hand in object frame"


def _f(name: str, typ: pa.DataType, doc: str, unit: str | None = None, nullable: bool = False) -> pa.Field:
    meta = {b"doc": doc.encode()}
    if unit:
        meta[b"unit"] = unit.encode()
    return pa.field(name, typ, nullable=nullable, metadata=meta)


SIM_COLUMNS = (
    "sim_status",
    "object_in_gripper",
    "object_motion_during_closing_linear",
    "object_motion_during_closing_angular",
    "object_motion_during_shaking_linear",
    "object_motion_during_shaking_angular",
    "final_opening",
    "sim_unstable_reason",
)

CHUNK_SCHEMA = pa.schema(
    [
        _f("grasp_id", pa.int64(), "grasp id in the object's grid"),
        _f("orientation_index", pa.int32(), "index into the SO(3) Hopf grid of the spec's level"),
        _f("position_x", pa.float64(), "hand origin x in the object frame", "m"),
        _f("position_y", pa.float64(), "hand origin y in the object frame", "m"),
        _f("position_z", pa.float64(), "hand origin z in the object frame", "m"),
        _f("quat_w", pa.float64(), "hand orientation in the object frame, scalar part"),
        _f("quat_x", pa.float64(), "hand orientation in the object frame, x"),
        _f("quat_y", pa.float64(), "hand orientation in the object frame, y"),
        _f("quat_z", pa.float64(), "hand orientation in the object frame, z"),
        _f("outcome", pa.string(), "feasibility outcome: feasible / empty / collision"),
        _f("sim_status", pa.string(), "simulation status ok / unstable; null if not simulated", nullable=True),
        _f("object_in_gripper", pa.bool_(), "object still between the fingers after shaking", nullable=True),
        _f("object_motion_during_closing_linear", pa.float64(), "integral of object linear speed rel. hand", "m", True),
        _f("object_motion_during_closing_angular", pa.float64(), "integral of object angular speed rel. hand", "rad", True),
        _f("object_motion_during_shaking_linear", pa.float64(), "integral of object linear speed rel. hand", "m", True),
        _f("object_motion_during_shaking_angular", pa.float64(), "integral of object angular speed rel. hand", "rad", True),
        _f("final_opening", pa.float64(), "distance between the pads at the end of the simulation", "m", True),
        _f("sim_unstable_reason", pa.string(), "why the simulation of an unstable grasp is not trusted; null if ok", nullable=True),
    ]
)
# The columns of schema version 1: all but the last.
_V1_NAMES = CHUNK_SCHEMA.names[:-1]


@dataclass(frozen=True)
class ChunkMeta:
    """What a chunk file says about itself (its Parquet key-value metadata)."""

    object_id: str
    grid_spec: dict
    grid_hash: str
    chunk: int
    id_start: int
    id_stop: int
    counts: dict[str, int]
    include_rejected: bool
    simulation_spec: dict | None = None

    def to_kv(self) -> dict[bytes, bytes]:
        d = {
            "schema_version": CHUNK_SCHEMA_VERSION,
            "object_id": self.object_id,
            "grid_spec": self.grid_spec,
            "grid_hash": self.grid_hash,
            "chunk": self.chunk,
            "id_start": self.id_start,
            "id_stop": self.id_stop,
            "counts": self.counts,
            "include_rejected": self.include_rejected,
            "simulation_spec": self.simulation_spec,
            "hand_frame": HAND_FRAME,
            "units": "m, rad; quaternions w,x,y,z",
        }
        return {META_PREFIX + k.encode(): json.dumps(v, sort_keys=True).encode() for k, v in d.items()}

    @classmethod
    def from_kv(cls, kv: dict[bytes, bytes] | None) -> ChunkMeta:
        kv = kv or {}
        try:
            d = {k[len(META_PREFIX) :].decode(): json.loads(v) for k, v in kv.items() if k.startswith(META_PREFIX)}
            if d.get("schema_version") not in READABLE_SCHEMA_VERSIONS:
                raise ChunkFileError(f"chunk schema version {d.get('schema_version')!r} is not one of {READABLE_SCHEMA_VERSIONS}")
            return cls(
                object_id=d["object_id"],
                grid_spec=d["grid_spec"],
                grid_hash=d["grid_hash"],
                chunk=int(d["chunk"]),
                id_start=int(d["id_start"]),
                id_stop=int(d["id_stop"]),
                counts={k: int(v) for k, v in d["counts"].items()},
                include_rejected=bool(d["include_rejected"]),
                simulation_spec=d.get("simulation_spec"),
            )
        except KeyError as e:
            raise ChunkFileError(f"chunk file metadata lacks {e}") from None


def chunk_relpath(object_id: str, grid_hash: str, chunk: int) -> str:
    """Path of a chunk file relative to the results root (POSIX separators)."""
    if not (isinstance(chunk, (int, np.integer)) and chunk >= 0):
        raise ChunkFileError(f"chunk number must be a non-negative integer, got {chunk!r}")
    for label, v in (("object id", object_id), ("grid hash", grid_hash)):
        if not (v and v.isalnum()):
            raise ChunkFileError(f"{label} must be alphanumeric, got {v!r}")
    return f"object_id={object_id}/grid_hash={grid_hash}/chunk-{int(chunk):08d}.parquet"


def chunk_table(
    chunk: Chunk,
    outcomes: np.ndarray,
    *,
    include_rejected: bool = False,
    sim_columns: dict[str, list] | None = None,
) -> pa.Table:
    """The chunk's rows as an Arrow table in :data:`CHUNK_SCHEMA`.

    ``sim_columns`` (optional) maps each of :data:`SIM_COLUMNS` to one value per
    *feasible* pose of the chunk, in id order (what
    ``graspgrid.simulation.SimulationResult.columns()`` returns); rows not simulated
    (rejected poses written with ``include_rejected``) stay null. Without it every
    simulation column is null.
    """
    outcomes = np.asarray(outcomes, np.uint8)
    if len(outcomes) != len(chunk):
        raise ValueError(f"{len(outcomes)} outcomes for a chunk of {len(chunk)} poses")
    keep = slice(None) if include_rejected else outcomes == Outcome.FEASIBLE
    n = int(np.count_nonzero(cast(np.ndarray, keep))) if not include_rejected else len(chunk)  # keep is the mask here
    names = np.asarray(OUTCOME_NAMES, dtype=object)
    cols = {
        "grasp_id": chunk.ids[keep],
        "orientation_index": chunk.orientation[keep].astype(np.int32),
        "position_x": chunk.positions[keep, 0],
        "position_y": chunk.positions[keep, 1],
        "position_z": chunk.positions[keep, 2],
        "quat_w": chunk.quats[keep, 0],
        "quat_x": chunk.quats[keep, 1],
        "quat_y": chunk.quats[keep, 2],
        "quat_z": chunk.quats[keep, 3],
        "outcome": names[outcomes[keep]],
    }
    arrays = [pa.array(cols[f.name], type=f.type) if f.name in cols else pa.nulls(n, f.type) for f in CHUNK_SCHEMA]
    table = pa.Table.from_arrays(arrays, schema=CHUNK_SCHEMA)
    return table if sim_columns is None else with_sim_columns(table, sim_columns)


def with_sim_columns(table: pa.Table, sim_columns: dict[str, list]) -> pa.Table:
    """``table`` (a chunk table) with its simulation columns set for its ``feasible`` rows, in row order.

    Other rows get nulls. Used to fill the simulation columns of a chunk file written by
    ``graspgrid filter``.
    """
    outcome = np.asarray(table.column("outcome").to_pylist(), dtype=object)
    rows = np.flatnonzero(outcome == OUTCOME_NAMES[Outcome.FEASIBLE])
    n = table.num_rows
    for name in SIM_COLUMNS:
        values = sim_columns[name]
        if len(values) != len(rows):
            raise ValueError(f"{len(values)} values of {name} for {len(rows)} feasible rows")
        full: list = [None] * n
        for r, v in zip(rows.tolist(), values):
            full[r] = v
        i = table.schema.get_field_index(name)
        table = table.set_column(i, CHUNK_SCHEMA.field(name), pa.array(full, type=CHUNK_SCHEMA.field(name).type))
    return table


def write_chunk(
    root: str | os.PathLike,
    object_id: str,
    spec: GridSpec,
    chunk: Chunk,
    outcomes: np.ndarray,
    *,
    include_rejected: bool = False,
    sim_columns: dict[str, list] | None = None,
    simulation_spec: dict | None = None,
) -> Path:
    """Write a filtered (and optionally simulated) chunk's file atomically under ``root``; returns its path.

    ``sim_columns``: see :func:`chunk_table`; ``simulation_spec``: the spec's ``to_dict()``,
    stored in the file metadata (required with ``sim_columns``).
    """
    if (sim_columns is None) != (simulation_spec is None):
        raise ValueError("sim_columns and simulation_spec go together")
    table = chunk_table(chunk, outcomes, include_rejected=include_rejected, sim_columns=sim_columns)
    meta = ChunkMeta(
        object_id=object_id,
        grid_spec=spec.to_dict(),
        grid_hash=spec.content_hash(),
        chunk=chunk.index,
        id_start=int(chunk.ids[0]) if len(chunk) else 0,
        id_stop=int(chunk.ids[-1]) + 1 if len(chunk) else 0,
        counts=outcome_counts(outcomes),
        include_rejected=include_rejected,
        simulation_spec=simulation_spec,
    )
    path = Path(root) / chunk_relpath(object_id, meta.grid_hash, chunk.index)
    write_table_atomic(table, meta, path)
    return path


def write_table_atomic(table: pa.Table, meta: ChunkMeta, path: Path) -> None:
    """Write ``table`` with ``meta`` to ``path``: temp file in the same directory, fsync, rename."""
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta.to_kv()})
    write_parquet_atomic(table, path)


def read_chunk(path: str | os.PathLike) -> tuple[pa.Table, ChunkMeta]:
    """Read a chunk file and its metadata; raises :class:`ChunkFileError` if it is not one."""
    try:
        pf = pq.ParquetFile(path)
        table = pf.read()
    except (OSError, pa.ArrowInvalid) as e:
        raise ChunkFileError(f"{path}: not a readable Parquet chunk file ({e})") from e
    meta = ChunkMeta.from_kv(table.schema.metadata)
    if table.schema.names == _V1_NAMES:  # a version 1 file: no unstable reasons recorded
        name = CHUNK_SCHEMA.names[-1]
        table = table.append_column(CHUNK_SCHEMA.field(name), pa.nulls(table.num_rows, CHUNK_SCHEMA.field(name).type))
    if not table.schema.remove_metadata().equals(CHUNK_SCHEMA.remove_metadata(), check_metadata=False):
        raise ChunkFileError(f"{path}: columns do not match the chunk schema v{CHUNK_SCHEMA_VERSION}")
    return table, meta
