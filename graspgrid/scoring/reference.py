"""The dense reference of one object: successful grid grasps read from chunk files.

A *reference dataset* is a results directory of chunk files (``graspgrid filter`` /
``graspgrid run`` output, :mod:`graspgrid.io.chunkio` layout) or one chunk file, of one
object and one grid spec. Its successful grasps R are the feasible rows with
``object_in_gripper`` true when the chunks were simulated; when no chunk was simulated,
R is the feasible set and ``labels`` says ``"feasible"`` (so coverage is then coverage
of the feasible grasps, and the caller is told). Mixing simulated and unsimulated
chunks, objects or grid specs is an error.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from graspgrid.errors import ChunkFileError
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.chunkio import ChunkMeta, read_chunk
from graspgrid.io.poses_io import table_poses


@dataclass(frozen=True)
class ReferenceSet:
    """positions (N,3) [m], quats (N,4) w,x,y,z, orientation (N,) int64, ijk (N,3) int64 of R."""

    object_id: str
    spec: GridSpec
    positions: np.ndarray
    quats: np.ndarray
    orientation: np.ndarray
    ijk: np.ndarray
    labels: str  # "simulated" or "feasible"
    feasible: int  # feasible rows read
    chunks: int

    def __len__(self) -> int:
        return len(self.positions)


def _chunk_paths(path: Path) -> list[Path]:
    if path.is_dir():
        files = sorted(path.rglob("chunk-*.parquet"))
    elif path.is_file():
        files = [path]
    else:
        raise ChunkFileError(f"{path}: no such file or directory")
    if not files:
        raise ChunkFileError(f"{path}: no chunk files (chunk-*.parquet) found")
    return files


def load_reference(path: str | os.PathLike) -> ReferenceSet:
    """Read the successful grid grasps of a reference dataset (see the module docstring)."""
    files = _chunk_paths(Path(path))
    return reference_from_chunks(((f, *read_chunk(f)) for f in files), str(path))


def reference_from_chunks(chunks: Iterable[tuple[object, pa.Table, ChunkMeta]], where: str) -> ReferenceSet:
    """The reference set of chunk tables: an iterable of (label for messages, table, metadata).

    Used by :func:`load_reference` (local files) and by workers reading a reference job's
    chunks from a results store.
    """
    pos, quat, ori, simulated, feasible, n = [], [], [], set(), 0, 0
    oid = spec_d = first = None
    for f, table, meta in chunks:
        n += 1
        if oid is None:
            oid, spec_d, first = meta.object_id, meta.grid_spec, f
        elif meta.object_id != oid or meta.grid_spec != spec_d:
            raise ChunkFileError(f"{f}: chunk of another object or grid spec than {first}")
        outcome = np.asarray(table.column("outcome").to_pylist(), dtype=object)
        feas = outcome == "feasible"
        feasible += int(feas.sum())
        sim = meta.simulation_spec is not None
        simulated.add(sim)
        keep = feas
        if sim:
            held = np.asarray(table.column("object_in_gripper").to_pylist(), dtype=object)
            keep = feas & (held == True)  # noqa: E712 - nulls are not successes
        p, q = table_poses(table)
        pos.append(p[keep])
        quat.append(q[keep])
        ori.append(table.column("orientation_index").to_numpy(zero_copy_only=False)[keep].astype(np.int64))
    if n == 0:
        raise ChunkFileError(f"{where}: no chunk files")
    if len(simulated) > 1:
        raise ChunkFileError(f"{where}: some chunks are simulated and some are not; simulate all of them first")
    assert oid is not None and spec_d is not None  # set by the first chunk
    spec = GridSpec.from_dict(spec_d)
    P = np.concatenate(pos)
    ijk = np.rint(P / spec.step).astype(np.int64)
    return ReferenceSet(
        oid, spec, P, np.concatenate(quat), np.concatenate(ori), ijk, "simulated" if simulated == {True} else "feasible", feasible, n
    )
