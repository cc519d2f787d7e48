"""Exporting a job's grasps to the files grasp-learning code reads: ACRONYM h5, GraspGen JSON, npz.

Input: the job's chunk files as a ``pyarrow.dataset.Dataset`` (one fragment per chunk
file, read in path order, i.e. chunk order, so rows come out in grasp-id order), the
object (:class:`ExportObject`) and the job's simulation spec. Only ``feasible`` rows are
grasps; which of them are written is :class:`ExportOptions`' choice. Every format carries
the grasp ids, the labels, the four motion records, ``final_opening`` (the distance
between the pads at the end of the episode, after both shakes [m]; NaN where unknown)
and the simulation spec's hash.

Formats (hand poses: the ACRONYM hand frame in the object frame, metres; the object's
mesh is the store's ``objects/<id>.ply``, in metres, scale 1):

* ``acronym`` (``.h5``), the layout of the ACRONYM data set: ``grasps/transforms`` (N,4,4)
  float64; ``grasps/qualities/<source>/object_in_gripper`` (N,) int64 1/0 (-1: not
  simulated) and ``.../object_motion_during_{closing,shaking}_{linear,angular}`` (N,)
  float64, plus ``.../final_opening`` and ``.../sim_status`` ("ok", "unstable", "" not
  simulated); ``grasps/grasp_ids`` (N,) int64; ``object/{file, scale, mass, com, density,
  friction, inertia, volume}`` (density and friction: the simulation's, so
  ``graspgrid simulate --poses FILE.h5`` simulates with the same physics);
  ``gripper/{type, configuration}``. ``<source>`` is ``graspgrid_mujoco``; since the
  ACRONYM tools and contact_graspnet's loaders hard-code ``grasps/qualities/flex``, that
  name is added as an HDF5 hard link to the same group (no extra bytes) unless
  ``flex_alias=False`` or some exported grasp is unsimulated (those tools read any
  non-zero label as a success). Root attributes: ``simulation_spec_hash``,
  ``simulation_spec`` (JSON), job id, grid hash and spec, object id, the selection.
* ``graspgen`` (``.json``), GraspGen's grasp-file layout: ``object{file, scale}``,
  ``grasps{transforms, object_in_gripper}`` (booleans: GraspGen indexes with it as a
  mask, so unsimulated grasps cannot be exported in this format), plus
  ``grasps{grasp_ids, final_opening, object_motion_during_*, sim_status}`` and a
  ``graspgrid`` record (spec hash, spec, job, counts); unknown numbers are ``null``.
* ``npz``: ``transforms`` (N,4,4) f8, ``labels`` (N,) i1 (1/0/-1 as above), ``motions``
  (N,4) f8 (columns in :data:`MOTION_FIELDS` order), ``ids`` (N,) i8, ``final_opening``
  (N,) f8, ``sim_status`` (N,) i1 (0 not simulated, 1 ok, 2 unstable), ``meta`` (a JSON
  string: spec hash, spec, object, job, column names). ``np.load(path)`` reads it.

Memory is bounded by one record batch plus, with ``max_grasps``, the chosen row
numbers: h5 datasets are chunked and resizable and grow per batch; JSON and npz arrays
are spooled to hidden files beside the output and assembled at the end. The subsample
is ``max_grasps`` rows drawn without replacement by ``numpy.random.default_rng(seed)``
from the eligible rows in order (a counting pass first), so the same job, options and
seed give the same file. The file appears atomically (hidden temporary + fsync +
rename): a failed export leaves no file and no temporary.
"""

from __future__ import annotations

import json
import os
import re
import time
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar, cast

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from graspgrid.errors import SpecError, StoreUnavailableError
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.resolver import BUILTIN_GRIPPERS, GripperResolver
from graspgrid.io.atomicfile import fsync_dir, temp_path_for

FORMATS = {"acronym": ".h5", "graspgen": ".json", "npz": ".npz"}
MEDIA_TYPES = {"acronym": "application/x-hdf5", "graspgen": "application/json", "npz": "application/zip"}
QUALITY_SOURCE = "graspgrid_mujoco"
MOTION_FIELDS = (
    "object_motion_during_closing_linear",
    "object_motion_during_closing_angular",
    "object_motion_during_shaking_linear",
    "object_motion_during_shaking_angular",
)
ACRONYM_GRIPPERS = {"franka_panda": "panda"}  # graspgrid gripper name -> ACRONYM's gripper/type
STATUS_CODES = {"": 0, "ok": 1, "unstable": 2}
READ_COLUMNS = (
    "grasp_id",
    "position_x",
    "position_y",
    "position_z",
    "quat_w",
    "quat_x",
    "quat_y",
    "quat_z",
    "outcome",
    "sim_status",
    "object_in_gripper",
    *MOTION_FIELDS,
    "final_opening",
)
BATCH_ROWS = 65536
EXPORT_FORMAT_VERSION = 1
_SOURCE_RE = re.compile(r"^[A-Za-z0-9_]{1,64}$")


class ExportExistsError(SpecError):
    """The output file exists and overwriting was not asked for."""


@dataclass(frozen=True)
class ExportOptions:
    """Which grasps to write. successes_only: held through shaking (sim_status ok); include_unsimulated:
    also feasible poses never simulated (labels -1 / NaN); max_grasps, seed: a deterministic subsample."""

    successes_only: bool = False
    include_unsimulated: bool = False
    max_grasps: int | None = None
    seed: int = 0
    quality_source: str = QUALITY_SOURCE
    flex_alias: bool = True

    def __post_init__(self) -> None:
        if self.max_grasps is not None and not (isinstance(self.max_grasps, int) and self.max_grasps >= 1):
            raise SpecError(f"max grasps must be a positive integer, got {self.max_grasps!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise SpecError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not _SOURCE_RE.match(self.quality_source):
            raise SpecError(f"quality source must be 1-64 letters, digits or _, got {self.quality_source!r}")


@dataclass(frozen=True)
class ExportObject:
    """The object record of an export: ``file`` relative to the store root, mass properties at the simulation's
    density (mass [kg], com (3,) [m], inertia (3,3) [kg m^2] about the com, volume [m^3]) and its friction."""

    object_id: str
    name: str
    file: str
    scale: float
    density: float
    friction: float
    mass: float
    volume: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]

    @classmethod
    def from_object(cls, obj, simulation_spec: dict | None, file: str | None = None) -> ExportObject:
        """From a :class:`~graspgrid.objects.mesh.GraspObject` and the job's spec dict (None: the default spec's physics)."""
        from graspgrid.simulation.spec import SimulationSpec

        spec = SimulationSpec.from_dict(simulation_spec) if simulation_spec is not None else SimulationSpec()
        mp = obj.mass_properties
        k = spec.density / mp.density  # constant density: mass and inertia scale with it
        return cls(
            object_id=obj.object_id,
            name=obj.name,
            file=file or f"objects/{obj.object_id}.ply",
            scale=1.0,
            density=float(spec.density),
            friction=float(spec.friction),
            mass=float(mp.volume * spec.density),
            volume=float(mp.volume),
            com=cast("tuple[float, float, float]", tuple(float(v) for v in mp.center_of_mass)),
            inertia=tuple(tuple(float(v) * k for v in row) for row in mp.inertia),
        )


@dataclass(frozen=True)
class ExportSummary:
    """What an export wrote: rows, of which successes / unsimulated; eligible rows before subsampling; bytes; seconds."""

    format: str
    path: str
    rows: int
    successes: int
    unsimulated: int
    eligible: int
    chunks: int
    bytes: int
    seconds: float
    sim_hash: str | None
    flex_alias: bool

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class GraspBatch:
    """Exported rows of one record batch: ids (n,) i8, transforms (n,4,4) f8, labels (n,) i1 (1/0/-1),
    motions (n,4) f8, final_opening (n,) f8 (NaN unknown), status (n,) i1 (STATUS_CODES)."""

    ids: np.ndarray
    transforms: np.ndarray
    labels: np.ndarray
    motions: np.ndarray
    final_opening: np.ndarray
    status: np.ndarray


def chunk_dataset(filesystem, paths: list[str]):
    """A ``pyarrow.dataset.Dataset`` of the chunk files at ``paths`` on ``filesystem`` (a job's committed chunks)."""
    import pyarrow.dataset as ds

    return ds.dataset(sorted(paths), filesystem=filesystem, format="parquet")


def export_grasps(
    dataset,
    fmt: str,
    out: str | os.PathLike,
    obj: ExportObject,
    *,
    simulation_spec: dict | None,
    grid_spec: dict,
    job_id: str | None = None,
    options: ExportOptions = ExportOptions(),
    overwrite: bool = False,
    progress: Callable[[int, int, int], None] | None = None,
    grippers: GripperResolver = BUILTIN_GRIPPERS,
) -> ExportSummary:
    """Write the grasps of ``dataset`` (a pyarrow Dataset of chunk files) to ``out`` in ``fmt``; see the module docstring.

    simulation_spec, grid_spec : the job's (``SimulationSpec`` / ``GridSpec`` dicts; the grid names the gripper).
    progress(chunks done, chunks, rows written) is called after each chunk file. Raises SpecError for a bad
    format or selection, ExportExistsError if ``out`` exists and not ``overwrite``, StoreUnavailableError on I/O
    errors.
    """
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.simulation.spec import build_sim_spec, sim_spec_hash

    if fmt not in FORMATS:
        raise SpecError(f"unknown export format {fmt!r}: one of {', '.join(FORMATS)}")
    if simulation_spec is None and options.successes_only:
        raise SpecError("the job was not simulated, so it has no successes to export (drop --successes-only)")
    if simulation_spec is None and not options.include_unsimulated:
        raise SpecError("the job was not simulated: pass --include-unsimulated to export its feasible poses unlabelled")
    if fmt == "graspgen" and options.include_unsimulated and not options.successes_only:
        raise SpecError("graspgen's object_in_gripper is a boolean mask: unsimulated poses cannot be exported to it")
    if simulation_spec is not None:  # the full spec, defaults filled in
        full_spec = build_sim_spec(simulation_spec)
        assert full_spec is not None  # a dict builds a spec
        simulation_spec = full_spec.to_dict()
    out = Path(out)
    if out.exists() and not overwrite:
        raise ExportExistsError(f"{out} exists (overwrite it with --force)")
    t0 = time.perf_counter()
    fragments = sorted(dataset.get_fragments(), key=lambda f: f.path)
    chosen, eligible = _choose_rows(fragments, options)
    sim_hash = sim_spec_hash(simulation_spec) if simulation_spec is not None else None
    grid = GridSpec.from_dict(grid_spec)
    gripper = grid.gripper_description(grippers)
    meta = {
        "graspgrid_export_version": EXPORT_FORMAT_VERSION,
        "simulation_spec_hash": sim_hash,
        "simulation_spec": simulation_spec,
        "job_id": job_id,
        "grid_hash": grid.content_hash(),
        "grid_spec": grid.to_dict(),
        "object_id": obj.object_id,
        "object_name": obj.name,
        "selection": {k: v for k, v in asdict(options).items() if k not in ("quality_source", "flex_alias")},
        "hand_frame": "ACRONYM hand frame (origin at the hand base, approach +z, fingers along +/-x) in the object frame",
        "units": "m, rad, kg",
    }
    tmp = temp_path_for(out)
    writer = _WRITERS[fmt](tmp, obj, meta, options, (ACRONYM_GRIPPERS.get(gripper.name, gripper.name), gripper.max_opening))
    rows = successes = unsimulated = 0
    seen = 0  # eligible rows before the current batch
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        writer.open()
        for k, frag in enumerate(fragments):
            for batch in frag.to_batches(columns=list(READ_COLUMNS), batch_size=BATCH_ROWS):
                n_eligible, g = _select(batch, options, chosen, seen)
                seen += n_eligible
                if g is not None:
                    writer.append(g)
                    rows += len(g.ids)
                    successes += int((g.labels == 1).sum())
                    unsimulated += int((g.status == 0).sum())
            if progress is not None:
                progress(k + 1, len(fragments), rows)
        alias = writer.finish(rows=rows, successes=successes, unsimulated=unsimulated)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, out)
        fsync_dir(out.parent)
    except OSError as e:
        raise StoreUnavailableError(f"cannot write {out}: {e}") from e
    finally:
        writer.cleanup()
        tmp.unlink(missing_ok=True)
    return ExportSummary(
        format=fmt,
        path=str(out),
        rows=rows,
        successes=successes,
        unsimulated=unsimulated,
        eligible=seen if eligible is None else eligible,
        chunks=len(fragments),
        bytes=out.stat().st_size,
        seconds=round(time.perf_counter() - t0, 3),
        sim_hash=sim_hash,
        flex_alias=alias,
    )


# ---------------------------------------------------------------------- selection


def _eligible(batch: pa.RecordBatch, options: ExportOptions) -> np.ndarray:
    """(n,) bool: the rows of ``batch`` the options export (before subsampling)."""
    feasible = pc.equal(batch.column("outcome"), "feasible")
    simulated = pc.is_valid(batch.column("sim_status"))
    if options.successes_only:
        ok = pc.and_(pc.equal(pc.fill_null(batch.column("sim_status"), ""), "ok"), pc.fill_null(batch.column("object_in_gripper"), False))
        keep = pc.and_(feasible, ok)
    elif options.include_unsimulated:
        keep = feasible
    else:
        keep = pc.and_(feasible, simulated)
    return np.asarray(pc.fill_null(keep, False).to_numpy(zero_copy_only=False), bool)


def _choose_rows(fragments, options: ExportOptions) -> tuple[np.ndarray | None, int | None]:
    """(sorted eligible-row numbers to keep, or None for all; the number of eligible rows, None if not counted)."""
    if options.max_grasps is None:
        return None, None  # no subsample: no counting pass
    cols = ["outcome", "sim_status", "object_in_gripper"]
    n = sum(int(_eligible(b, options).sum()) for f in fragments for b in f.to_batches(columns=cols, batch_size=BATCH_ROWS))
    if n <= options.max_grasps:
        return None, n
    rng = np.random.default_rng(options.seed)
    return np.sort(rng.choice(n, size=options.max_grasps, replace=False)), n


def _select(batch: pa.RecordBatch, options: ExportOptions, chosen: np.ndarray | None, seen: int) -> tuple[int, GraspBatch | None]:
    """(eligible rows in ``batch``, the rows of it to write or None); ``seen``: eligible rows before it."""
    keep = _eligible(batch, options)
    n_eligible = int(keep.sum())
    rows = np.flatnonzero(keep)
    if chosen is not None:  # eligible rows seen..seen+n_eligible-1 of the job; keep those drawn
        lo, hi = np.searchsorted(chosen, [seen, seen + n_eligible])
        rows = rows[chosen[lo:hi] - seen]
    if not len(rows):
        return n_eligible, None
    t = batch.take(pa.array(rows))

    def num(name: str) -> np.ndarray:
        return np.asarray(t.column(name).to_numpy(zero_copy_only=False), np.float64)

    status_col = t.column("sim_status")
    simulated = np.asarray(pc.is_valid(status_col).to_numpy(zero_copy_only=False), bool)
    held = np.asarray(pc.fill_null(t.column("object_in_gripper"), False).to_numpy(zero_copy_only=False), bool)
    status = np.array([STATUS_CODES[s or ""] for s in status_col.to_pylist()], np.int8)
    quats = np.stack([num(c) for c in ("quat_w", "quat_x", "quat_y", "quat_z")], axis=1)
    positions = np.stack([num(c) for c in ("position_x", "position_y", "position_z")], axis=1)
    return n_eligible, GraspBatch(
        ids=np.asarray(t.column("grasp_id").to_numpy(), np.int64),
        transforms=poses_to_matrices(positions, quats),  # the computation the simulator was fed
        labels=np.where(simulated, held.astype(np.int8), np.int8(-1)).astype(np.int8),
        motions=np.stack([num(c) for c in MOTION_FIELDS], axis=1),
        final_opening=num("final_opening"),
        status=status,
    )


# ---------------------------------------------------------------------- writers


class _Writer:
    def __init__(self, tmp: Path, obj: ExportObject, meta: dict, options: ExportOptions, gripper: tuple[str, float]):
        self.tmp, self.obj, self.meta, self.options = tmp, obj, meta, options
        self.gripper_type, self.opening = gripper  # ACRONYM gripper name, maximum opening [m]
        self.spools: dict[str, Path] = {}

    def open(self) -> None: ...

    def append(self, g: GraspBatch) -> None: ...

    def finish(self, *, rows: int, successes: int, unsimulated: int) -> bool:
        """Complete the file at ``self.tmp``; returns whether a ``flex`` alias was written."""
        return False

    def _spool(self, name: str):
        p = self.tmp.with_name(f"{self.tmp.name}.{name}")
        self.spools[name] = p
        return open(p, "wb")

    def cleanup(self) -> None:
        for p in self.spools.values():
            p.unlink(missing_ok=True)


class _AcronymWriter(_Writer):
    def open(self) -> None:
        import h5py

        self.f = h5py.File(self.tmp, "w")
        q = self.f.create_group(f"grasps/qualities/{self.options.quality_source}")
        self.ds = {
            "transforms": self._grow(self.f["grasps"], "transforms", (4, 4), np.float64),
            "grasp_ids": self._grow(self.f["grasps"], "grasp_ids", (), np.int64),
            "object_in_gripper": self._grow(q, "object_in_gripper", (), np.int64),
            **{m: self._grow(q, m, (), np.float64) for m in MOTION_FIELDS},
            "final_opening": self._grow(q, "final_opening", (), np.float64),
            "sim_status": self._grow(q, "sim_status", (), h5py.string_dtype("utf-8")),
        }
        o = self.obj
        strings = h5py.string_dtype("utf-8")
        self.f.create_dataset("object/file", data=o.file, dtype=strings)
        for name in ("scale", "mass", "density", "friction", "volume"):
            self.f.create_dataset(f"object/{name}", data=np.float64(getattr(o, name)))
        self.f.create_dataset("object/com", data=np.asarray(o.com, np.float64))
        self.f.create_dataset("object/inertia", data=np.asarray(o.inertia, np.float64))
        self.f.create_dataset("gripper/type", data=self.gripper_type, dtype=strings)
        self.f.create_dataset("gripper/configuration", data=np.array([self.opening / 2], np.float64))

    @staticmethod
    def _grow(group, name: str, tail: tuple, dtype):
        chunk_rows = 1024 if tail else 16384
        return group.create_dataset(
            name, shape=(0, *tail), maxshape=(None, *tail), dtype=dtype, chunks=(chunk_rows, *tail), compression="gzip", compression_opts=4
        )

    def append(self, g: GraspBatch) -> None:
        names = {0: "", 1: "ok", 2: "unstable"}
        values = {
            "transforms": g.transforms,
            "grasp_ids": g.ids,
            "object_in_gripper": g.labels.astype(np.int64),
            **{m: g.motions[:, i] for i, m in enumerate(MOTION_FIELDS)},
            "final_opening": g.final_opening,
            "sim_status": np.array([names[int(s)] for s in g.status], dtype=object),
        }
        for name, v in values.items():
            d = self.ds[name]
            n = d.shape[0]
            d.resize(n + len(v), axis=0)
            d[n:] = v

    def finish(self, *, rows: int, successes: int, unsimulated: int) -> bool:
        src = self.options.quality_source
        alias = self.options.flex_alias and src != "flex" and unsimulated == 0
        if alias:
            self.f["grasps/qualities/flex"] = self.f[f"grasps/qualities/{src}"]  # a hard link: same data
        attrs = {
            **self.meta,
            "rows": rows,
            "successes": successes,
            "unsimulated": unsimulated,
            "quality_source": src,
            "flex_alias": bool(alias),
        }
        for k, v in attrs.items():
            self.f.attrs[k] = v if isinstance(v, (str, int, float, bool)) else json.dumps(v, sort_keys=True)
        self.f.close()
        return alias

    def cleanup(self) -> None:
        f = getattr(self, "f", None)
        if f is not None and f.id.valid:
            f.close()


def _json_values(a: np.ndarray) -> str:
    """Comma-separated JSON of ``a``'s elements (NaN as null), no brackets."""
    if a.dtype.kind == "f" and np.isnan(a).any():
        a = np.where(np.isnan(a), None, a.astype(object))  # type: ignore[call-overload]  # numpy's stubs reject a None fill; an object array takes it
    return json.dumps(a.tolist())[1:-1]


class _GraspGenWriter(_Writer):
    ARRAYS: ClassVar[tuple[str, ...]] = ("transforms", "object_in_gripper", "grasp_ids", "final_opening", *MOTION_FIELDS, "sim_status")

    def open(self) -> None:
        self.fh = {name: self._spool(name) for name in self.ARRAYS}
        self.started: set[str] = set()

    def append(self, g: GraspBatch) -> None:
        names = np.array(["", "ok", "unstable"], dtype=object)
        values = {
            "transforms": g.transforms,
            "object_in_gripper": g.labels == 1,
            "grasp_ids": g.ids,
            "final_opening": g.final_opening,
            **{m: g.motions[:, i] for i, m in enumerate(MOTION_FIELDS)},
            "sim_status": names[g.status],
        }
        for name, v in values.items():
            self.fh[name].write(((", " if name in self.started else "") + _json_values(v)).encode())
            self.started.add(name)

    def finish(self, *, rows: int, successes: int, unsimulated: int) -> bool:
        for fh in self.fh.values():
            fh.close()
        head = {"file": self.obj.file, "scale": self.obj.scale}
        tail = {
            **self.meta,
            "rows": rows,
            "successes": successes,
            "unsimulated": unsimulated,
            "object": asdict(self.obj),
            "gripper": {"type": self.gripper_type, "max_opening": self.opening},
        }
        with open(self.tmp, "wb") as out:
            out.write(b'{"object": ' + json.dumps(head).encode() + b', "grasps": {')
            for i, name in enumerate(self.ARRAYS):
                out.write((", " if i else "").encode() + json.dumps(name).encode() + b": [")
                with open(self.spools[name], "rb") as fh:
                    while block := fh.read(1 << 20):
                        out.write(block)
                out.write(b"]")
            out.write(b'}, "graspgrid": ' + json.dumps(tail, sort_keys=True).encode() + b"}\n")
        return False


class _NpzWriter(_Writer):
    ARRAYS: ClassVar[dict[str, tuple[tuple, str]]] = {
        "transforms": ((4, 4), "<f8"),
        "labels": ((), "|i1"),
        "motions": ((4,), "<f8"),
        "ids": ((), "<i8"),
        "final_opening": ((), "<f8"),
        "sim_status": ((), "|i1"),
    }

    def open(self) -> None:
        self.fh = {name: self._spool(name) for name in self.ARRAYS}

    def append(self, g: GraspBatch) -> None:
        values = {
            "transforms": g.transforms,
            "labels": g.labels,
            "motions": g.motions,
            "ids": g.ids,
            "final_opening": g.final_opening,
            "sim_status": g.status,
        }
        for name, v in values.items():
            self.fh[name].write(np.ascontiguousarray(v, dtype=self.ARRAYS[name][1]).tobytes())

    def finish(self, *, rows: int, successes: int, unsimulated: int) -> bool:
        for fh in self.fh.values():
            fh.close()
        meta = {
            **self.meta,
            "rows": rows,
            "successes": successes,
            "unsimulated": unsimulated,
            "object": asdict(self.obj),
            "gripper": {"type": self.gripper_type, "max_opening": self.opening},
            "motions_columns": list(MOTION_FIELDS),
            "labels": "1 held, 0 dropped, -1 not simulated",
            "sim_status": {v: k or "not simulated" for k, v in STATUS_CODES.items()},
        }
        with zipfile.ZipFile(self.tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=4) as z:
            for name, (tail, descr) in self.ARRAYS.items():
                with z.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array_header_1_0(member, {"descr": descr, "fortran_order": False, "shape": (rows, *tail)})
                    with open(self.spools[name], "rb") as fh:
                        while block := fh.read(1 << 20):
                            member.write(block)
            with z.open("meta.npy", "w") as member:
                np.save(member, np.array(json.dumps(meta, sort_keys=True)), allow_pickle=False)
        return False


_WRITERS = {"acronym": _AcronymWriter, "graspgen": _GraspGenWriter, "npz": _NpzWriter}
