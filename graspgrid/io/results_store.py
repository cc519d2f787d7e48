"""The results store: the job layout on top of :class:`graspgrid.io.object_store.ObjectStore`.

Layout under the root::

    objects/<object id>.ply                        processed object geometry (graspgrid.io.object_store)
    jobs/<job id>/dataset/object_id=<id>/grid_hash=<hash>/chunk-<k, 8 digits>.parquet
    jobs/<job id>/attempts/chunk-<k>/<uuid>         one empty marker per execution attempt
    jobs/<job id>/manifest.json                    chunks, rows, sha256 of every committed chunk
    jobs/<job id>/evaluation/<name>                an evaluation job's results (curves.json, coverage.png, missed.parquet)

``jobs/<job id>/dataset`` is one Hive-partitioned Parquet dataset (partition columns
``object_id`` and ``grid_hash``) that ``pyarrow.dataset``, DuckDB and pandas read as is.
The chunk file format is :mod:`graspgrid.io.chunkio`'s.

Delivery is *at least once*: a chunk may run twice (a worker dies after writing, a
controller dies before recording it). Its file path is a function of (job, object, grid,
chunk), and every write replaces the whole file atomically (see graspgrid.io.object_store), so a
rerun replaces the file rather than adding rows. Hidden temporaries left by a crash are
ignored by dataset readers (names starting with ``.``) and removed by
:meth:`ResultsStore.sweep_temporaries`.

Fault injection (tests only): with ``GRASPGRID_FAULT_POINT`` set to one of
:data:`FAULT_POINTS` (and optionally ``GRASPGRID_FAULT_CHUNK`` to a chunk number, and
``GRASPGRID_FAULT_ONCE`` to a path so that only the first writer to create it crashes),
the writing process exits abruptly (``os._exit(86)``) at that point of a chunk write.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import uuid
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, BinaryIO, ClassVar

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from graspgrid.errors import ChunkFileError, StoreUnavailableError
from graspgrid.io.chunkio import ChunkMeta, chunk_relpath
from graspgrid.io.object_store import WRITE_POINTS, ObjectStore, check_id, redact_uri

__all__ = ["FAULT_EXIT_CODE", "FAULT_POINTS", "ChunkManifest", "ResultsStore", "StoredChunk", "redact_uri"]

FAULT_POINTS = WRITE_POINTS
FAULT_EXIT_CODE = 86
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


@dataclass(frozen=True)
class StoredChunk:
    """Where a chunk file went: path relative to the job's dataset, its sha256 and size [bytes]."""

    relpath: str
    sha256: str
    bytes: int

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ChunkManifest:
    """A committed chunk's manifest entry: what a worker returns for it, the ledger keeps, and the job's
    ``manifest.json`` lists (the :data:`PUBLISHED` fields, :meth:`published`).

    chunk : the chunk's number. relpath, sha256, bytes : its stored file (:class:`StoredChunk`).
    rows : rows in the file. poses : grid ids (or samples) the chunk covers. counts : poses per outcome.
    attempt : the execution's number (the store's attempt markers, :meth:`ResultsStore.mark_attempt`).
    extra : what a worker adds for the ledger only, in its order: ``simulated`` / ``sim_succeeded`` (the ledger's
        job counters), timings, its pid, an evaluation chunk's CPU seconds, a final chunk's ``kind`` and ``summary``.

    :meth:`to_dict` is the JSON form (the fields, then ``extra``); :meth:`from_dict` reads it back.
    """

    chunk: int
    relpath: str
    sha256: str
    bytes: int
    rows: int
    poses: int
    counts: Mapping[str, int]
    attempt: int
    extra: Mapping[str, Any] = field(default_factory=dict)

    FIELDS: ClassVar[tuple[str, ...]] = ("chunk", "relpath", "sha256", "bytes", "rows", "poses", "counts", "attempt")
    # a chunk's entry in the job's manifest.json (and the REST manifest), in this order
    PUBLISHED: ClassVar[tuple[str, ...]] = ("chunk", "relpath", "rows", "poses", "sha256", "bytes", "counts", "attempt")

    @classmethod
    def of(
        cls, k: int, stored: StoredChunk, *, rows: int, poses: int, counts: Mapping[str, int], attempt: int, **extra: Any
    ) -> ChunkManifest:
        """The entry of chunk ``k`` stored as ``stored``; keyword ``extra`` fields follow in the order given."""
        return cls(
            chunk=int(k),
            relpath=stored.relpath,
            sha256=stored.sha256,
            bytes=stored.bytes,
            rows=int(rows),
            poses=int(poses),
            counts={key: int(v) for key, v in counts.items()},
            attempt=attempt,
            extra=extra,
        )

    def to_dict(self) -> dict:
        d = {name: getattr(self, name) for name in self.FIELDS}
        d["counts"] = dict(self.counts)
        return {**d, **self.extra}

    def published(self) -> dict:
        """The entry as the job's manifest lists it (:data:`PUBLISHED`: no timings, no worker details)."""
        d = self.to_dict()
        return {name: d[name] for name in self.PUBLISHED}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ChunkManifest:
        """Inverse of :meth:`to_dict` (KeyError naming a missing field)."""
        return cls(**{name: d[name] for name in cls.FIELDS}, extra={k: v for k, v in d.items() if k not in cls.FIELDS})


class ResultsStore(ObjectStore):
    """A results store rooted at ``uri`` (a local path or any ``pyarrow.fs`` URI): objects plus jobs."""

    # ------------------------------------------------------------------ paths

    def job_dir(self, job_id: str) -> str:
        return self.path("jobs", check_id("job id", job_id))

    def dataset_dir(self, job_id: str) -> str:
        """The job's Parquet dataset directory (a path on :attr:`fs`)."""
        return self.job_dir(job_id) + "/dataset"

    def chunk_path(self, job_id: str, object_id: str, grid_hash: str, chunk: int) -> str:
        return self.dataset_dir(job_id) + "/" + chunk_relpath(object_id, grid_hash, chunk)

    # ------------------------------------------------------------------ chunks

    def write_chunk_table(self, job_id: str, table: pa.Table, meta: ChunkMeta) -> StoredChunk:
        """Serialise ``table`` with ``meta`` as a chunk file (chunkio's format) and store it atomically."""
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta.to_kv()})
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink, compression="zstd", write_statistics=True)
        return self.write_chunk_bytes(
            job_id, chunk_relpath(meta.object_id, meta.grid_hash, meta.chunk), sink.getvalue().to_pybytes(), meta.chunk
        )

    def write_chunk_bytes(self, job_id: str, relpath: str, data: bytes, chunk: int | None = None) -> StoredChunk:
        """Store a complete chunk file's bytes at ``relpath`` in the job's dataset, replacing any old one."""
        if ".." in relpath.split("/") or relpath.startswith("/"):
            raise ChunkFileError(f"bad chunk path {relpath!r}")
        digest = hashlib.sha256(data).hexdigest()
        self._write_atomic(self.dataset_dir(job_id) + "/" + relpath, data, chunk=chunk)
        self._at_write_point("after_rename", chunk)
        return StoredChunk(relpath=relpath, sha256=digest, bytes=len(data))

    def read_chunk_bytes(self, job_id: str, relpath: str) -> bytes:
        if ".." in relpath.split("/") or relpath.startswith("/"):
            raise ChunkFileError(f"bad chunk path {relpath!r}")
        return self._read(self.dataset_dir(job_id) + "/" + relpath)

    def list_chunk_files(self, job_id: str) -> list[str]:
        """Relative paths of every visible ``*.parquet`` file in the job's dataset (temporaries excluded)."""
        base = self.dataset_dir(job_id)
        try:
            infos = self.fs.get_file_info(pafs.FileSelector(base, recursive=True, allow_not_found=True))
        except OSError as e:
            raise StoreUnavailableError(f"cannot list {base}: {e}") from e
        out = []
        for i in infos:
            name = i.path.rsplit("/", 1)[-1]
            if i.type == pafs.FileType.File and name.endswith(".parquet") and not name.startswith("."):
                out.append(i.path[len(base) + 1 :])
        return sorted(out)

    def dataset(self, job_id: str):
        """The job's results as a ``pyarrow.dataset.Dataset`` (Hive partitioning: object_id, grid_hash)."""
        import pyarrow.dataset as ds

        return ds.dataset(self.dataset_dir(job_id), filesystem=self.fs, format="parquet", partitioning="hive")

    def mark_attempt(self, job_id: str, chunk: int) -> int:
        """Record that an attempt at ``chunk`` started; returns how many attempts have started so far."""
        d = self.job_dir(job_id) + f"/attempts/chunk-{int(chunk):08d}"
        self._write_atomic(d + "/" + uuid.uuid4().hex, b"")
        try:
            infos = self.fs.get_file_info(pafs.FileSelector(d, allow_not_found=True))
        except OSError as e:
            raise StoreUnavailableError(f"cannot list {d}: {e}") from e
        return sum(1 for i in infos if i.type == pafs.FileType.File and not i.path.rsplit("/", 1)[-1].startswith("."))

    def sweep_temporaries(self, job_id: str) -> int:
        """Delete hidden temporaries a crashed writer left in the job's dataset; returns how many."""
        base = self.dataset_dir(job_id)
        infos = self.fs.get_file_info(pafs.FileSelector(base, recursive=True, allow_not_found=True))
        n = 0
        for i in infos:
            if i.type == pafs.FileType.File and ".tmp-" in i.path.rsplit("/", 1)[-1]:
                self.fs.delete_file(i.path)
                n += 1
        return n

    # ------------------------------------------------------------------ manifests

    def write_manifest(self, job_id: str, manifest: dict) -> str:
        p = self.job_dir(job_id) + "/manifest.json"
        self._write_atomic(p, json.dumps(manifest, sort_keys=True, indent=1).encode())
        return p

    def read_manifest(self, job_id: str) -> dict:
        return json.loads(self._read(self.job_dir(job_id) + "/manifest.json"))

    # ------------------------------------------------------------------ evaluation files

    def _eval_path(self, job_id: str, name: str) -> str:
        if not (isinstance(name, str) and _NAME_RE.match(name)):
            raise ChunkFileError(f"bad evaluation file name {name!r}")
        return self.job_dir(job_id) + "/evaluation/" + name

    def write_eval_file(self, job_id: str, name: str, data: bytes) -> StoredChunk:
        """Store one result file of an evaluation job atomically (replacing it); returns its relpath and sha256."""
        self._write_atomic(self._eval_path(job_id, name), data)
        return StoredChunk(relpath="evaluation/" + name, sha256=hashlib.sha256(data).hexdigest(), bytes=len(data))

    def read_eval_file(self, job_id: str, name: str) -> bytes:
        """An evaluation job's result file; FileNotFoundError if it was not written (yet)."""
        return self._read(self._eval_path(job_id, name))

    # ------------------------------------------------------------------ fault injection

    def _at_write_point(self, point: str, chunk: int | None, out: BinaryIO | None = None, data: bytes = b"") -> None:
        if not _fault_armed(point, chunk):
            return
        if out is not None:  # mid_write: leave half a file behind, as a crash would
            out.write(data[: len(data) // 2])
            out.flush()
            if self.is_local:  # a local file; an upload stream has nothing to fsync
                os.fsync(out.fileno())
        os._exit(FAULT_EXIT_CODE)


@functools.lru_cache(maxsize=16)
def open_results_store(uri: str) -> ResultsStore:
    """One :class:`ResultsStore` per URI in this process (worker tasks open the store they are given once)."""
    return ResultsStore(uri)


def _fault_armed(point: str, chunk: int | None) -> bool:
    if os.environ.get("GRASPGRID_FAULT_POINT") != point or chunk is None:
        return False
    want = os.environ.get("GRASPGRID_FAULT_CHUNK")
    if want is not None and want != str(chunk):
        return False
    once = os.environ.get("GRASPGRID_FAULT_ONCE")  # a path: fire only for the process that creates it
    if once:
        try:
            os.close(os.open(once, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False
    return True
