"""The containers under several formats, read as untrusted bytes: .npy streams (the header, so the row count, checked
before the data is read), zip/npz archives and their members (a pickled member unpickled into arrays only), and the
.npy / .npz bytes the writers produce (never pickled).
"""

from __future__ import annotations

import io
import pickle
import zipfile
import zlib
from typing import Any, ClassVar

import numpy as np

from graspgrid.errors import GraspSetError
from graspgrid.io.grasp_formats.validate import check_count


def open_zip(data: bytes) -> zipfile.ZipFile:
    """``data`` as a zip archive; GraspSetError (field ``file``) if it is not one."""
    try:
        return zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, OSError, ValueError, NotImplementedError) as e:
        raise GraspSetError(f"not a readable npz/zip file ({e})", field="file") from None


def npy_header(fh, field: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran_order, dtype) of the .npy stream ``fh``, left at the start of the data."""
    try:
        version = np.lib.format.read_magic(fh)
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = read(fh)
    except Exception as e:  # numpy parses the header with ast/tokenize: any of their errors means "not an .npy"
        raise GraspSetError(f"not a readable .npy array ({e})", field=field) from None
    return tuple(shape), bool(fortran), dtype


def read_npy(fh, field: str, max_rows: int) -> np.ndarray:
    """A numeric array from an open .npy stream; its rows are counted against ``max_rows`` before the data is read."""
    shape, fortran, dtype = npy_header(fh, field)
    if dtype.kind not in "biuf" or dtype.hasobject:
        raise GraspSetError(f"must be a numeric array, got dtype {dtype}", field=field)
    check_count(shape[0] if shape else 1, max_rows, field)
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    try:
        raw = fh.read(size)
    except (OSError, EOFError, zlib.error, zipfile.BadZipFile) as e:
        raise GraspSetError(f"truncated or corrupt data ({e})", field=field) from None
    if len(raw) != size:
        raise GraspSetError(f"truncated: {len(raw)} of {size} data bytes", field=field)
    a = np.frombuffer(raw, dtype=dtype)
    return a.reshape(shape[::-1]).T if fortran else a.reshape(shape)


class _ArraysOnly(pickle.Unpickler):
    """Builds dicts, lists, numbers and numpy arrays only: a file cannot name any other callable."""

    ALLOWED: ClassVar[frozenset[tuple[str, str]]] = frozenset(
        {
            ("numpy.core.multiarray", "_reconstruct"),
            ("numpy._core.multiarray", "_reconstruct"),
            ("numpy.core.multiarray", "scalar"),
            ("numpy._core.multiarray", "scalar"),
            ("numpy", "ndarray"),
            ("numpy", "dtype"),
        }
    )

    def find_class(self, module: str, name: str):
        if (module, name) in self.ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"{module}.{name} is not allowed in a grasp file")


def npz_member(z: zipfile.ZipFile, name: str, max_rows: int, *, pickled_dict: bool = False) -> Any:
    """One member of an npz: a numeric array (header checked first), or, with ``pickled_dict``, a pickled dict of arrays."""
    field = name.removesuffix(".npy")
    try:
        info = z.getinfo(name)
        fh = z.open(info)
    except KeyError:
        raise GraspSetError("missing from the npz", field=field) from None
    except (zipfile.BadZipFile, OSError, ValueError, NotImplementedError) as e:
        raise GraspSetError(f"unreadable ({e})", field=field) from None
    try:
        with fh:
            shape, _, dtype = npy_header(fh, field)
            if dtype.kind != "O":
                return read_npy(z.open(info), field, max_rows)
            if not (pickled_dict and shape == ()):
                raise GraspSetError(f"an object array of shape {shape}: expected numbers", field=field)
            if info.file_size > 256 * max_rows + (1 << 20):  # 16 float64 a grasp plus pickle framing, with room
                raise GraspSetError(f"{info.file_size:,} bytes is too large for {max_rows:,} grasps", field=field)
            obj = _ArraysOnly(fh).load()  # np.save wrote a 0-d object array holding the dict
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError) as e:  # NotImplementedError: a bad zip version
        raise GraspSetError(f"truncated or unreadable ({e})", field=field) from None
    except (pickle.UnpicklingError, ValueError, TypeError, AttributeError, IndexError, KeyError) as e:
        raise GraspSetError(f"not a dict of arrays ({type(e).__name__}: {e})", field=field) from None
    obj = obj.item() if isinstance(obj, np.ndarray) and obj.shape == () and obj.dtype.kind == "O" else obj
    if not isinstance(obj, dict):
        raise GraspSetError(f"expected a dict {{segment: array}}, got {type(obj).__name__}", field=field)
    return obj


def npy_bytes(a: np.ndarray) -> bytes:
    """``a`` as .npy bytes (no pickle)."""
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """``arrays`` as compressed .npz bytes (no pickle)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy's stubs want **kwds of ArrayLike
    return buf.getvalue()
