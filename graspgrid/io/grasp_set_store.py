"""Uploaded grasp sets in the results store: content-addressed data, as objects and grippers are.

Layout under the store's root::

    grasp_sets/<id>.npz    poses (N,4,4) float64 [m], ACRONYM hand frame of the meta's gripper, in the object
                           frame; scores (N,) float64 when the set has them (numpy npz, no pickles)
    grasp_sets/<id>.json   meta: id, name, format, grasps (N), has_scores, gripper, gripper_hash,
                           content_hash, created_at [unix s]

The id is the first 16 hex digits of sha256(GraspSet.content_hash() | gripper hash): the same poses
converted for another gripper are another set (a format's conversion depends on the gripper, and a
set is scored only against a reference of its gripper). Both files are written atomically (the
store's write: a temporary file fsynced and renamed, or one upload); the meta is written last, so
a set whose meta exists is complete. Storing a set again writes nothing (idempotent). Reading checks
the poses and scores against the content hash, so a damaged copy is refused, not scored.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import time

import numpy as np
import pyarrow.fs as pafs

from graspgrid.errors import ChunkFileError, StoreUnavailableError

GRASP_SET_DIR = "grasp_sets"
_ID = re.compile(r"^[0-9a-f]{16}$")


def grasp_set_id(content_hash: str, gripper_hash: str) -> str:
    """The stored id of a set with this content hash converted for the gripper with this hash."""
    return hashlib.sha256(f"{content_hash}|{gripper_hash}".encode()).hexdigest()[:16]


def _path(store, gid: str, ext: str) -> str:
    if not isinstance(gid, str) or not _ID.match(gid):
        raise ChunkFileError(f"grasp set id must be 16 hex digits, got {gid!r}")
    return store.path(GRASP_SET_DIR, f"{gid}.{ext}")


def _content_hash(poses: np.ndarray, scores: np.ndarray | None) -> str:
    """GraspSet.content_hash() of these arrays (sha256 over the float64 bytes of poses, then b'scores' + scores)."""
    h = hashlib.sha256(np.ascontiguousarray(poses, np.float64).tobytes())
    if scores is not None:
        h.update(b"scores")
        h.update(np.ascontiguousarray(scores, np.float64).tobytes())
    return h.hexdigest()[:16]


def put_grasp_set(store, gs, *, gripper: str, gripper_hash: str) -> tuple[dict, bool]:
    """Store a :class:`~graspgrid.io.grasp_formats.GraspSet` converted for ``gripper``; returns (meta, created)."""
    content = gs.content_hash()
    gid = grasp_set_id(content, gripper_hash)
    old = grasp_set_meta(store, gid)
    if old is not None:
        return old, False
    buf = io.BytesIO()
    arrays = {"poses": np.ascontiguousarray(gs.poses, np.float64)}
    if gs.scores is not None:
        arrays["scores"] = np.ascontiguousarray(gs.scores, np.float64)
    np.savez(buf, **arrays)  # type: ignore[arg-type]  # numpy's stubs want **kwds of ArrayLike
    meta = {
        "id": gid,
        "name": gs.name or "",
        "format": gs.format,
        "grasps": len(gs.poses),
        "has_scores": gs.scores is not None,
        "gripper": gripper,
        "gripper_hash": gripper_hash,
        "content_hash": content,
        "bytes": buf.tell(),
        "created_at": time.time(),
    }
    store._write_atomic(_path(store, gid, "npz"), buf.getvalue())
    store._write_atomic(_path(store, gid, "json"), json.dumps(meta, sort_keys=True).encode())  # last: marks it complete
    return meta, True


def grasp_set_meta(store, gid: str) -> dict | None:
    """The meta of stored set ``gid``, or None when there is none."""
    try:
        return json.loads(store._read(_path(store, gid, "json")))
    except FileNotFoundError:
        return None


def load_grasp_set(store, gid: str) -> tuple[dict, np.ndarray, np.ndarray | None]:
    """(meta, poses (N,4,4), scores (N,) or None) of stored set ``gid``; ChunkFileError if absent or damaged."""
    meta = grasp_set_meta(store, gid)
    if meta is None:
        raise ChunkFileError(f"grasp set {gid} is not in the results store {store.display_uri}")
    try:
        with np.load(io.BytesIO(store._read(_path(store, gid, "npz"))), allow_pickle=False) as z:
            poses = np.asarray(z["poses"], np.float64)
            scores = np.asarray(z["scores"], np.float64) if "scores" in z.files else None
    except (FileNotFoundError, ValueError, KeyError, OSError) as e:
        raise ChunkFileError(f"grasp set {gid}: its poses file is missing or unreadable ({e})") from None
    if _content_hash(poses, scores) != meta["content_hash"] or len(poses) != meta["grasps"]:
        raise ChunkFileError(f"grasp set {gid}: the stored poses do not match its content hash: the copy is damaged")
    return meta, poses, scores


def list_grasp_sets(store, *, limit: int = 50, offset: int = 0) -> tuple[list[dict], int]:
    """A page of the stored sets' metas, newest first (ties by id), and the total count."""
    base = store.path(GRASP_SET_DIR)
    try:
        infos = store.fs.get_file_info(pafs.FileSelector(base, allow_not_found=True))
    except OSError as e:
        raise StoreUnavailableError(f"cannot list {base}: {e}") from e
    ids = sorted(
        n[:-5]
        for n in (i.path.rsplit("/", 1)[-1] for i in infos if i.type == pafs.FileType.File)
        if n.endswith(".json") and _ID.match(n[:-5])
    )
    metas = [m for m in (grasp_set_meta(store, g) for g in ids) if m is not None]
    metas.sort(key=lambda m: (-float(m.get("created_at", 0.0)), m["id"]))
    return metas[offset : offset + limit], len(metas)
