"""``graspgrid simulate``: label grasps in MuJoCo.

Two forms:

* ``graspgrid simulate --object REF --poses FILE.npy|FILE.parquet --out FILE.parquet`` — arbitrary
  grasps: (N,4,4) hand poses (or a Parquet pose table, see :mod:`graspgrid.io.poses_io`) in the object frame (metres, the ACRONYM hand frame). The
  output has one row per pose (``pose_index``, position, quaternion w,x,y,z, and the
  simulation columns of the chunk schema); its metadata carries the simulation spec.
* ``graspgrid simulate [--object REF] --poses FILE.h5 --out FILE.parquet`` — an ACRONYM grasp
  file (:mod:`graspgrid.io.acronym`): its ``grasps/transforms``, with the density and friction of
  its ``object/`` group unless ``--density`` / ``--friction`` are given. Without ``--object``
  the mesh is the file's ``object/file`` (found beside the h5) scaled by ``object/scale``.
* ``graspgrid simulate --object REF --chunks PATH [PATH ...]`` — fill the simulation
  columns of chunk files written by ``graspgrid filter`` (files, or directories searched
  for ``chunk-*.parquet``), in place and atomically.

The simulation spec is the default :class:`~graspgrid.simulation.SimulationSpec`, with
``--density``, ``--friction`` and ``--timestep`` applied, or the JSON file given with ``--spec``
(then ``--density`` / ``--friction`` / the ACRONYM file's values still override it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from graspgrid.errors import ChunkFileError, SpecError
from graspgrid.io.atomicfile import write_parquet_atomic

from .common import add_gripper_arg, add_object_args, gripper_from_args, print_json
from .progress import CommandProgress, add_quiet_arg


def register(sub) -> None:
    p = sub.add_parser("simulate", help="simulate grasps in MuJoCo (poses file, or fill chunk files)")
    add_object_args(p, required=False)
    p.set_defaults(density=None)  # None: the ACRONYM file's, else the spec's (150 kg/m^3)
    p.add_argument("--friction", type=float, default=None, help="friction coefficient (default: the ACRONYM file's, else 1.0)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--poses", type=Path, help="hand poses in the object frame [m]: (N,4,4) .npy, or .parquet with the chunk schema's pose columns"
    )
    src.add_argument("--chunks", type=Path, nargs="+", metavar="PATH", help="chunk files or result directories to fill")
    p.add_argument("--out", type=Path, help="output Parquet file (with --poses)")
    p.add_argument("--spec", type=Path, help="simulation spec JSON (SimulationSpec.to_dict()); overrides the defaults")
    p.add_argument("--timestep", type=float, default=None, help="integration step [s] (default 0.002)")
    add_gripper_arg(p, default=None)
    p.add_argument("--threads", type=int, default=1, help="rollout threads (results do not depend on it)")
    p.add_argument("--batch-size", type=int, default=64, help="grasps per rollout call")
    p.add_argument("--cache-dir", type=Path, default=None, help="convex decomposition cache (default ~/.cache/graspgrid/coacd)")
    add_quiet_arg(p)
    p.set_defaults(func=run)


def sim_spec_from_args(args, acronym=None):
    """The spec: --spec JSON, else the spec a graspgrid export recorded in the ACRONYM file, else the defaults;
    then density / friction from the ACRONYM file, then from the command line."""
    from graspgrid.simulation.spec import SimulationSpec

    if args.spec is not None:
        try:
            d = json.loads(Path(args.spec).read_text())
        except (OSError, ValueError) as e:
            raise SpecError(f"{args.spec}: not a readable JSON simulation spec ({e})") from None
        spec = SimulationSpec.from_dict(d)
    elif acronym is not None and acronym.simulation_spec is not None:
        spec = SimulationSpec.from_dict(acronym.simulation_spec)  # re-simulate as the exporting job did
    else:
        spec = SimulationSpec()
    over: dict[str, object] = {}
    for name in ("density", "friction"):
        v = getattr(args, name, None)
        if v is None and acronym is not None:
            v = getattr(acronym, name)
        if v is not None:
            over[name] = float(v)
    if getattr(args, "gripper", None) is not None:
        over["gripper"], _ = gripper_from_args(args)
    if over:
        d = spec.to_dict()
        if "gripper" in over:
            d.pop("gripper_hash", None)  # the other gripper's geometry hash comes from it
        spec = SimulationSpec.from_dict({**d, **over})
    if args.timestep is not None:
        spec = spec.with_timestep(args.timestep)
    return spec


def run(args: argparse.Namespace) -> int:
    from graspgrid.simulation.rollout import GraspSimulator

    if args.poses is not None and args.out is None:
        raise SpecError("--poses needs --out FILE.parquet")
    if args.threads < 1 or args.batch_size < 1:
        raise SpecError("--threads and --batch-size must be >= 1")
    acronym = None
    if args.poses is not None:
        from graspgrid.io.acronym import is_acronym_file, read_acronym

        acronym = read_acronym(args.poses) if is_acronym_file(args.poses) else None
    spec = sim_spec_from_args(args, acronym)
    obj = _object(args, acronym, spec.density)
    poses = (acronym.transforms if acronym is not None else _load_poses(args.poses)) if args.poses is not None else None
    files = _chunk_files(args.chunks) if args.chunks is not None else None
    _, grippers = gripper_from_args(args)
    gripper = spec.gripper_description(grippers)
    with GraspSimulator(obj, spec, nthread=args.threads, batch_size=args.batch_size, cache_dir=args.cache_dir, gripper=gripper) as sim:
        if poses is not None:
            with CommandProgress("simulate", len(poses), unit="grasps", quiet=args.quiet) as progress:
                res = sim.simulate(poses, progress=progress.update)
            _write_poses_result(args.out, obj, spec, poses, res)
            summary = {"poses": len(res), "succeeded": res.succeeded, "unstable": res.unstable, "out": str(args.out)}
            seconds = res.seconds
        else:
            from graspgrid.pipeline import simulate_chunk_file

            n = ok = bad = 0
            seconds = 0.0
            with CommandProgress("simulate", len(files), unit="files", quiet=args.quiet) as progress:
                for f in files:
                    s = simulate_chunk_file(f, obj, sim)
                    n, ok, bad, seconds = n + s.simulated, ok + s.succeeded, bad + s.unstable, seconds + s.sim_seconds
                    progress.advance(note=f"{f}: {s.simulated} simulated, {s.succeeded} held, {s.unstable} unstable")
            summary = {"files": len(files), "poses": n, "succeeded": ok, "unstable": bad}
    summary.update(
        {
            "object": obj.name,
            "object_id": obj.object_id,
            "sim_hash": spec.content_hash(),
            "success_rate": summary["succeeded"] / summary["poses"] if summary["poses"] else None,
            "grasps_per_second": summary["poses"] / seconds if seconds else None,
        }
    )
    print_json(summary)
    return 0


def _object(args, acronym, density: float):
    """--object (with --scale), else the ACRONYM file's own mesh at its scale."""
    from graspgrid.objects.catalog import resolve_object

    if args.object is not None:
        return resolve_object(args.object, scale=args.scale, density=density)
    if acronym is None:
        raise SpecError("--object is required (it may be left out only with an ACRONYM .h5 --poses file)")
    from graspgrid.io.acronym import acronym_mesh_path

    scale = args.scale if args.scale is not None else acronym.scale
    return resolve_object(str(acronym_mesh_path(acronym)), scale=scale, density=density)


def _load_poses(path: Path) -> np.ndarray:
    """(N,4,4) poses from a .npy array or a .parquet pose table (e.g. `graspgrid sample` output)."""
    from graspgrid.io.poses_io import load_poses

    return load_poses(path)


def _chunk_files(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            out.extend(sorted(p.rglob("chunk-*.parquet")))
        elif p.is_file():
            out.append(p)
        else:
            raise ChunkFileError(f"{p}: no such file or directory")
    if not out:
        raise ChunkFileError("no chunk files found")
    return out


def _write_poses_result(out: Path, obj, spec, T: np.ndarray, res) -> None:
    import pyarrow as pa

    from graspgrid.geometry.transforms import matrices_to_poses
    from graspgrid.io.chunkio import CHUNK_SCHEMA, SIM_COLUMNS

    pos, quat = matrices_to_poses(T) if len(T) else (np.zeros((0, 3)), np.zeros((0, 4)))
    cols = res.columns()
    fields = [pa.field("pose_index", pa.int64(), nullable=False)]
    arrays = [pa.array(np.arange(len(T)), pa.int64())]
    for i, c in enumerate(("position_x", "position_y", "position_z")):
        fields.append(CHUNK_SCHEMA.field(c))
        arrays.append(pa.array(pos[:, i], pa.float64()))
    for i, c in enumerate(("quat_w", "quat_x", "quat_y", "quat_z")):
        fields.append(CHUNK_SCHEMA.field(c))
        arrays.append(pa.array(quat[:, i], pa.float64()))
    for c in SIM_COLUMNS:
        fields.append(CHUNK_SCHEMA.field(c))
        arrays.append(pa.array(cols[c], CHUNK_SCHEMA.field(c).type))
    meta = {
        b"graspgrid.object_id": json.dumps(obj.object_id).encode(),
        b"graspgrid.simulation_spec": json.dumps(spec.to_dict(), sort_keys=True).encode(),
        b"graspgrid.units": b'"m, rad; quaternions w,x,y,z; hand pose in the object frame"',
    }
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
    write_parquet_atomic(table, out)
