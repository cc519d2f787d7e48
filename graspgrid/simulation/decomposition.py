"""Convex decomposition of grasp objects (CoACD), cached by mesh content and settings.

MuJoCo collides every mesh geom as its convex hull, so a concave object (a mug, a
bowl) must be carried as several convex pieces or the fingers would close on the hull
of the mug's opening. CoACD (Wei et al. 2022) cuts the mesh into approximately convex
parts; the run is slow (seconds for a simple cup, minutes for a 16k-face YCB mesh),
so its result is cached on disk under

    <cache dir>/<mesh hash>-<settings hash>.npz

where the mesh hash covers the float64 vertices and int64 faces and the settings hash
covers :class:`~graspgrid.simulation.spec.DecompositionSpec` and the CoACD version.
The cache directory is, in order: the ``cache_dir`` argument, ``$GRASPGRID_CACHE_DIR/coacd``,
``~/.cache/graspgrid/coacd``. Cache files are written atomically (temp + rename), so
concurrent workers decomposing the same mesh at worst both compute it.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from graspgrid.errors import MeshError
from graspgrid.simulation.spec import DecompositionSpec

log = logging.getLogger(__name__)

DECOMPOSITION_FORMAT = 1


@dataclass(frozen=True)
class Decomposition:
    """Convex pieces of an object, in the object frame [m].

    hulls : tuple of (vertices (V_i,3) float64, faces (F_i,3) int32), each a convex hull.
    method : "convex" (the mesh was already convex: its own hull) or "coacd".
    seconds : wall time of the decomposition when it was computed (0 if cached & unknown).
    cached : whether this result came from the cache.
    """

    hulls: tuple[tuple[np.ndarray, np.ndarray], ...]
    method: str
    seconds: float
    cached: bool
    key: str

    def __len__(self) -> int:
        return len(self.hulls)


def default_cache_dir() -> Path:
    env = os.environ.get("GRASPGRID_CACHE_DIR")
    if env:
        return Path(env) / "coacd"
    return Path.home() / ".cache" / "graspgrid" / "coacd"


def mesh_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    return h.hexdigest()[:16]


def settings_hash(spec: DecompositionSpec) -> str:
    d = {"spec": asdict(spec), "coacd": _coacd_version(), "format": DECOMPOSITION_FORMAT}
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def decompose(
    mesh: trimesh.Trimesh,
    spec: DecompositionSpec | None = None,
    *,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> Decomposition:
    """Convex pieces of ``mesh`` (a closed solid in metres), from the cache when possible."""
    spec = spec or DecompositionSpec()
    key = f"{mesh_hash(mesh.vertices, mesh.faces)}-{settings_hash(spec)}"
    path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = path / f"{key}.npz"
    if use_cache and path.is_file():
        try:
            return _load(path, key)
        except Exception as e:  # a corrupt cache file is recomputed, never trusted
            log.warning("ignoring unreadable decomposition cache %s: %s", path, e)
    t0 = time.perf_counter()
    hulls, method = _compute(mesh, spec)
    seconds = time.perf_counter() - t0
    dec = Decomposition(hulls=hulls, method=method, seconds=seconds, cached=False, key=key)
    if use_cache:
        _save(path, dec)
    return dec


# ------------------------------------------------------------------------- compute


def _compute(mesh: trimesh.Trimesh, spec: DecompositionSpec) -> tuple[tuple, str]:
    hull = mesh.convex_hull
    if hull.volume > 0 and mesh.volume >= (1.0 - spec.convex_tolerance) * hull.volume:
        return (_hull_arrays(hull),), "convex"
    import coacd

    coacd.set_log_level("error")
    cm = coacd.Mesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32))
    try:
        parts = coacd.run_coacd(
            cm,
            threshold=spec.threshold,
            max_convex_hull=spec.max_convex_hull,
            preprocess_mode=spec.preprocess_mode,
            preprocess_resolution=spec.preprocess_resolution,
            resolution=spec.resolution,
            mcts_nodes=spec.mcts_nodes,
            mcts_iterations=spec.mcts_iterations,
            mcts_max_depth=spec.mcts_max_depth,
            max_ch_vertex=spec.max_ch_vertex,
            seed=spec.seed,
        )
    except Exception as e:
        raise MeshError(f"CoACD could not decompose the mesh: {e}") from e
    hulls = []
    for v, f in parts:
        v = np.asarray(v, np.float64)
        if len(v) < 4:
            continue
        try:
            h = trimesh.Trimesh(v, np.asarray(f), process=True).convex_hull
        except Exception:  # degenerate (flat) piece: drop it
            continue
        if h.volume > 1e-12:
            hulls.append(_hull_arrays(h))
    if not hulls:
        raise MeshError("CoACD returned no usable convex pieces")
    # A canonical order (by centroid) so equal decompositions compile to equal models.
    hulls.sort(key=lambda vf: tuple(np.round(vf[0].mean(axis=0), 9)))
    return tuple(hulls), "coacd"


def _hull_arrays(h: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(h.vertices, np.float64), np.ascontiguousarray(h.faces, np.int32)


def _coacd_version() -> str:
    try:
        from importlib.metadata import version

        return version("coacd")
    except Exception:  # pragma: no cover
        return "unknown"


# --------------------------------------------------------------------------- cache


def _save(path: Path, dec: Decomposition) -> None:
    arrays = {"method": np.array(dec.method), "seconds": np.array(dec.seconds), "n": np.array(len(dec.hulls))}
    for i, (v, f) in enumerate(dec.hulls):
        arrays[f"v{i}"] = v
        arrays[f"f{i}"] = f
    tmp = path.parent / f".{path.name}.tmp-{uuid.uuid4().hex}.npz"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, allow_pickle=True, **arrays)  # numpy's default, named so mypy does not match **arrays to it
        os.replace(tmp, path)
    except OSError as e:  # an unwritable cache only costs time
        log.warning("cannot write decomposition cache %s: %s", path, e)
    finally:
        if tmp.exists():
            tmp.unlink(missing_ok=True)


def _load(path: Path, key: str) -> Decomposition:
    with np.load(path, allow_pickle=False) as z:
        n = int(z["n"])
        hulls = tuple((np.asarray(z[f"v{i}"], np.float64), np.asarray(z[f"f{i}"], np.int32)) for i in range(n))
        return Decomposition(hulls=hulls, method=str(z["method"]), seconds=float(z["seconds"]), cached=True, key=key)
