"""Atomic local file writes: a reader sees the old file or the complete new one, never a part.

The data goes to a hidden temporary file in the target's own directory (same
filesystem, so the rename is atomic), is fsynced, renamed over the target with
``os.replace``, and the directory is fsynced so the rename survives a crash. Dataset
readers skip the temporaries: pyarrow ignores names starting with ``.``.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import pyarrow as pa
import pyarrow.parquet as pq

from graspgrid.errors import StoreUnavailableError


def temp_path_for(path: Path) -> Path:
    """A unique hidden temporary name beside ``path``."""
    return path.parent / f".{path.name}.tmp-{uuid.uuid4().hex}"


def write_atomic(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, fsync, rename over ``path``.

    Raises :class:`StoreUnavailableError` (retryable) on an I/O error, leaving any
    previous file at ``path`` untouched and no temporary behind.
    """
    path = Path(path)
    tmp = temp_path_for(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except OSError as e:
        raise StoreUnavailableError(f"cannot write {path}: {e}") from e
    finally:
        if tmp.exists():
            tmp.unlink(missing_ok=True)
    return path


def write_parquet_atomic(table: pa.Table, path: str | os.PathLike) -> Path:
    """Write ``table`` (zstd, with statistics) to ``path`` atomically (see :func:`write_atomic`)."""
    return write_atomic(path, lambda fh: pq.write_table(table, fh, compression="zstd", write_statistics=True))


def fsync_dir(d: str | os.PathLike) -> None:
    """fsync a directory (makes a rename in it durable); a no-op where directories cannot be opened."""
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
