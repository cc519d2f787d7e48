"""The object store: where processed object geometry lives, on any ``pyarrow.fs`` filesystem.

A store is a root on a local directory (the default), ``file:///abs/path``, or an object
store such as ``s3://bucket/prefix`` (query parameters as ``pyarrow.fs.FileSystem.from_uri``
takes them, e.g. ``s3://bucket/prefix?endpoint_override=127.0.0.1:9000&scheme=http&region=us-east-1``;
credentials from the usual AWS environment variables, or ``s3://KEY:SECRET@bucket``).

Layout under the root (this module's part; the job layout is :mod:`graspgrid.io.results_store`'s)::

    objects/<object id>.ply      processed object geometry (binary PLY, float64 vertices, metres)
    objects/<object id>.json     {"object_id", "name"}: the name of its first upload (exports' object_name)
    grippers/<gripper id>.json   uploaded grippers' normalized descriptions (graspgrid.grippers.stored)

A store is a :class:`graspgrid.grippers.resolver.GripperSource`: a process resolves uploaded
gripper ids from the store it hands its resolver (``GripperResolver(store=store)``).

Atomicity. Every write replaces a whole file. On a local filesystem it goes to a hidden
temporary file in the target directory, is fsynced and renamed over the final path; on an
object store the file is uploaded in one request, which the store makes visible atomically.
Either way a reader sees no file, the old file or the new complete file, never a torn one.
Subclasses observe the write points through :meth:`ObjectStore._at_write_point` (the
scheduler's store injects faults there in tests).
"""

from __future__ import annotations

import json
import os
import re
import uuid
from functools import cached_property
from typing import BinaryIO
from urllib.parse import urlsplit, urlunsplit

import pyarrow as pa
import pyarrow.fs as pafs

from graspgrid.errors import ChunkFileError, StoreUnavailableError
from graspgrid.grippers.resolver import GripperResolver
from graspgrid.io.atomicfile import fsync_dir

WRITE_POINTS = ("before_write", "mid_write", "before_rename", "after_rename")
_ID_RE = re.compile(r"^[A-Za-z0-9]{1,64}$")
MAX_NAME = 256  # characters of an object's name


def check_id(label: str, v: str) -> str:
    """``v`` if it is 1-64 alphanumeric characters (safe as a path component), else ChunkFileError."""
    if not (isinstance(v, str) and _ID_RE.match(v)):
        raise ChunkFileError(f"{label} must be 1-64 alphanumeric characters, got {v!r}")
    return v


def redact_uri(uri: str) -> str:
    """``uri`` without credentials (user:password@) and without query parameters that look secret."""
    parts = urlsplit(uri)
    if not parts.scheme or len(parts.scheme) == 1:  # a local path (or a Windows drive letter)
        return uri
    netloc = parts.netloc.rsplit("@", 1)[-1]
    query = "&".join(q for q in parts.query.split("&") if q and not re.match(r"(?i)(secret|session|access)", q))
    return urlunsplit((parts.scheme, netloc, parts.path, query, ""))


class ObjectStore:
    """An object store rooted at ``uri`` (a local path or any ``pyarrow.fs`` URI)."""

    def __init__(self, uri: str | os.PathLike):
        uri = os.fspath(uri)
        if "://" not in uri:
            uri = os.path.abspath(uri)  # workers resolve it, and their working directory is not ours
        self.uri = uri
        try:
            self.fs, root = pafs.FileSystem.from_uri(uri)
        except (pa.ArrowInvalid, OSError, ValueError) as e:
            raise StoreUnavailableError(f"cannot open results store {redact_uri(self.uri)}: {e}") from e
        self.root = root.rstrip("/")
        self.is_local = isinstance(self.fs, pafs.LocalFileSystem)
        if self.is_local:
            os.makedirs(self.root, exist_ok=True)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({redact_uri(self.uri)!r})"

    @property
    def display_uri(self) -> str:
        return redact_uri(self.uri)

    # ------------------------------------------------------------------ paths

    def path(self, *parts: str) -> str:
        return "/".join([self.root, *parts])

    # ------------------------------------------------------------------ objects

    def put_object(self, object_id: str, ply: bytes, *, name: str | None = None) -> str:
        """Save an object's processed geometry (binary PLY) and, given, its ``name``; returns its path. Idempotent."""
        p = self.path("objects", check_id("object id", object_id) + ".ply")
        self._write_atomic(p, ply)
        if name is not None:
            self.put_object_name(object_id, name)
        return p

    def put_object_name(self, object_id: str, name: str) -> str:
        """Record ``name`` as the object's, unless it has one already (ids are content hashes: the same geometry
        uploaded again under another name keeps its first name, as the ledger does); returns the name kept.
        A name longer than :data:`MAX_NAME` characters is cut there."""
        if not (isinstance(name, str) and name):
            raise ChunkFileError(f"object name must be a non-empty text, got {name!r}")
        name = name[:MAX_NAME]
        known = self.object_name(object_id)
        if known is not None:
            return known
        doc = {"object_id": object_id, "name": name}
        self._write_atomic(self._name_path(object_id), json.dumps(doc, ensure_ascii=False).encode())
        return name

    def object_name(self, object_id: str) -> str | None:
        """The name recorded with the object (its first upload's), or None (stored before names were kept)."""
        try:
            doc = json.loads(self._read(self._name_path(object_id)))
        except FileNotFoundError:
            return None
        except ValueError as e:
            raise ChunkFileError(f"object {object_id}'s name file is not JSON: {e}") from None
        name = doc.get("name") if isinstance(doc, dict) else None
        return name if isinstance(name, str) and name else None

    def _name_path(self, object_id: str) -> str:
        return self.path("objects", check_id("object id", object_id) + ".json")

    def has_object(self, object_id: str) -> bool:
        return self._info(self.path("objects", check_id("object id", object_id) + ".ply")).type == pafs.FileType.File

    def get_object(self, object_id: str) -> bytes:
        p = self.path("objects", check_id("object id", object_id) + ".ply")
        try:
            return self._read(p)
        except FileNotFoundError:
            raise ChunkFileError(f"object {object_id} is not in the results store {self.display_uri}") from None

    # ------------------------------------------------------------------ grippers

    def _gripper_path(self, gripper_id: str) -> str:
        return self.path("grippers", check_id("gripper id", gripper_id) + ".json")

    def put_gripper(self, desc) -> tuple[str, bool]:
        """Store a GripperDescription's normalized form under its content hash; (id, created). Idempotent:
        a gripper already stored is not written again."""
        from graspgrid.grippers.stored import description_to_stored

        gid = desc.content_hash()
        p = self._gripper_path(gid)
        if self._info(p).type == pafs.FileType.File:
            return gid, False
        self._write_atomic(p, description_to_stored(desc))
        return gid, True

    @cached_property
    def grippers(self) -> GripperResolver:
        """The resolver of this store's process: the built-ins and the grippers uploaded here."""
        return GripperResolver(store=self)

    def load_gripper(self, gripper_id: str):
        """The stored GripperDescription ``gripper_id``, or None if this store has none by that id.

        ChunkFileError if the stored copy does not rebuild as that id."""
        from graspgrid.grippers.stored import description_from_stored

        try:
            data = self._read(self._gripper_path(gripper_id))
        except FileNotFoundError:
            return None
        return description_from_stored(data, gripper_id)

    def list_gripper_ids(self) -> list[str]:
        """Ids of every gripper stored here, sorted (temporaries excluded)."""
        base = self.path("grippers")
        try:
            infos = self.fs.get_file_info(pafs.FileSelector(base, allow_not_found=True))
        except OSError as e:
            raise StoreUnavailableError(f"cannot list {base}: {e}") from e
        names = (i.path.rsplit("/", 1)[-1] for i in infos if i.type == pafs.FileType.File)
        return sorted(n[: -len(".json")] for n in names if n.endswith(".json") and _ID_RE.match(n[: -len(".json")]))

    # ------------------------------------------------------------------ primitives

    def _info(self, p: str) -> pafs.FileInfo:
        try:
            return self.fs.get_file_info(p)
        except OSError as e:
            raise StoreUnavailableError(f"results store {self.display_uri} unreachable: {e}") from e

    def _read(self, p: str) -> bytes:
        try:
            with self.fs.open_input_stream(p) as fh:
                return fh.read()
        except FileNotFoundError:
            raise
        except OSError as e:
            if self._info(p).type == pafs.FileType.NotFound:
                raise FileNotFoundError(p) from None
            raise StoreUnavailableError(f"cannot read {p}: {e}") from e

    def _at_write_point(self, point: str, chunk: int | None, out: BinaryIO | None = None, data: bytes = b"") -> None:
        """Called at each of :data:`WRITE_POINTS` of a write (``out``/``data`` at "mid_write"); a no-op here."""

    def _write_atomic(self, p: str, data: bytes, *, chunk: int | None = None) -> None:
        if self.is_local:
            self._write_local(p, data, chunk)
            return
        try:
            self._at_write_point("before_write", chunk)
            # One upload request: the object becomes visible only when it completes.
            with self.fs.open_output_stream(p) as out:
                self._at_write_point("mid_write", chunk, out, data)
                out.write(data)
                self._at_write_point("before_rename", chunk)  # the upload is not complete until close()
        except OSError as e:
            raise StoreUnavailableError(f"cannot write {p} to {self.display_uri}: {e}") from e

    def _write_local(self, p: str, data: bytes, chunk: int | None) -> None:
        d, name = p.rsplit("/", 1)
        tmp = f"{d}/.{name}.tmp-{uuid.uuid4().hex}"
        try:
            os.makedirs(d, exist_ok=True)
            self._at_write_point("before_write", chunk)
            with open(tmp, "wb") as fh:
                self._at_write_point("mid_write", chunk, fh, data)
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            self._at_write_point("before_rename", chunk)
            os.replace(tmp, p)
            fsync_dir(d)
        except OSError as e:
            raise StoreUnavailableError(f"cannot write {p}: {e}") from e
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)


def load_stored_object(store: ObjectStore, object_id: str):
    """The object saved under ``object_id`` in the store, checked to reload as that id.

    A copy that reloads with another content hash is not that object (ChunkFileError):
    workers refuse to compute on it. Its name is the one recorded at upload (exports write it as
    ``object_name``), else the id.
    """
    from graspgrid.objects.mesh import load_object

    name = store.object_name(object_id) or object_id
    obj = load_object(store.get_object(object_id), file_type="ply", name=name)
    if obj.object_id != object_id:
        raise ChunkFileError(f"stored object {object_id} reloads as {obj.object_id}: the store copy is not that object")
    return obj
