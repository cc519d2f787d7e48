"""``graspgrid view``: look at an object and a set of its grasps, offline.

Sources (one of):

* ``--job ID [--store DIR]`` — a job's results in a results store (object from ``objects/<id>.ply``);
* ``--evaluation ID [--store DIR]`` — an evaluation's missed reference grasps (``missed.parquet``);
* ``--chunk FILE`` — one chunk file (object from ``--object REF``, or the store by the file's object id);
* ``--poses FILE`` — a ``.npy`` (N,4,4) or Parquet pose table (needs ``--object REF``).

Writes ONE self-contained HTML file (three.js and the dashboard's viewer module inlined, the data
inlined as JSON; it loads nothing from anywhere) or, with ``--glb``, a binary glTF scene (the
object plus one thin-box gripper marker per grasp). Markers are coloured by label: success,
failure, unstable, unsimulated, missed. ``--max`` caps the markers (a deterministic subsample).
"""

from __future__ import annotations

import argparse
import io
import json
import re
from importlib import resources
from pathlib import Path

from graspgrid.errors import ChunkFileError, SpecError
from graspgrid.io import viewer

from .common import add_no_effect_option, add_object_args, add_store_arg, object_from_args, print_json
from .progress import QUIET_NOOP_HELP, add_quiet_arg

_OBJECT_IN_PATH = re.compile(r"object_id=([0-9A-Za-z]+)")


def register(sub) -> None:
    p = sub.add_parser("view", help="write a self-contained HTML viewer (or a GLB scene) of an object and its grasps")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--job", metavar="ID", help="a job's results in --store")
    src.add_argument("--evaluation", metavar="ID", help="an evaluation's missed reference grasps in --store")
    src.add_argument("--chunk", type=Path, metavar="FILE", help="one chunk file (.parquet)")
    src.add_argument("--poses", type=Path, metavar="FILE", help="poses: .npy (N,4,4) or a .parquet pose table")
    add_store_arg(p)
    add_object_args(p, required=False, density=False)  # only the mesh is drawn
    add_no_effect_option(p, "--density", "view", type=float, metavar="KG_M3")
    p.add_argument(
        "--max",
        type=int,
        default=viewer.DEFAULT_MAX,
        metavar="N",
        help=f"draw at most N grasps, a deterministic subsample (default {viewer.DEFAULT_MAX})",
    )
    p.add_argument("--successes-only", action="store_true", help="only grasps that held the object in simulation")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--out", type=Path, default=Path("graspgrid-view.html"), help="HTML file to write (default graspgrid-view.html)")
    out.add_argument("--glb", type=Path, metavar="OUT.glb", help="write a GLB scene instead of HTML")
    add_quiet_arg(p, help=QUIET_NOOP_HELP)
    p.set_defaults(func=run)


def ui_asset(relpath: str) -> str:
    """Text of a dashboard file (``service/ui/<relpath>``), the same files the controller serves."""
    return resources.files("service").joinpath("ui", relpath).read_text(encoding="utf-8")


def _store(args):
    from graspgrid.io.results_store import ResultsStore

    return ResultsStore(args.store)


def _stored_mesh(store, object_id: str) -> dict:
    import trimesh

    mesh: trimesh.Trimesh = trimesh.load(io.BytesIO(store.get_object(object_id)), file_type="ply", process=False, force="mesh")  # type: ignore[assignment]
    return viewer.mesh_payload(mesh.vertices, mesh.faces)


def _object_id_of(store, job_id: str) -> str:
    files = store.list_chunk_files(job_id)
    ids = {m.group(1) for f in files if (m := _OBJECT_IN_PATH.search(f))}
    if not ids:
        raise ChunkFileError(f"job {job_id} has no chunk files in {store.display_uri}")
    if len(ids) > 1:
        raise ChunkFileError(f"job {job_id} holds chunks of several objects: {sorted(ids)}")
    return ids.pop()


def _mesh(args, store_object_id: str | None) -> dict:
    if args.object:
        obj = object_from_args(args)
        return viewer.mesh_payload(obj.mesh.vertices, obj.mesh.faces)
    if store_object_id is None:
        raise SpecError("name the object with --object REF (mesh file, builtin:box or ycb:<name>)")
    return _stored_mesh(_store(args), store_object_id)


def build_payload(args) -> tuple[dict, str]:
    """({"mesh", "grasps"}, title) for the selected source."""
    import pyarrow.parquet as pq

    if args.max is not None and args.max < 0:
        raise SpecError(f"--max must be >= 0, got {args.max}")
    if args.job or args.evaluation:
        store = _store(args)
        job_id = args.job or args.evaluation
        object_id = _object_id_of(store, job_id)
        if args.job:
            grasps = viewer.dataset_payload(store.dataset(job_id), max_n=args.max, successes_only=args.successes_only)
            title = f"job {job_id}"
        else:
            try:
                table = pq.read_table(io.BytesIO(store.read_eval_file(job_id, "missed.parquet")))
            except FileNotFoundError:
                raise ChunkFileError(f"evaluation {job_id} has no missed.parquet in {store.display_uri} (not finished?)") from None
            grasps = viewer.table_payload(table, max_n=args.max, default="missed")
            title = f"evaluation {job_id}: missed reference grasps"
        mesh = _mesh(args, object_id) if args.object else _stored_mesh(store, object_id)
        return {"mesh": mesh, "grasps": grasps}, title
    if args.chunk:
        from graspgrid.io.poses_io import read_pose_table

        table = read_pose_table(args.chunk)
        stored_id = (table.schema.metadata or {}).get(b"graspgrid.object_id")  # chunkio's metadata, JSON-encoded
        grasps = viewer.table_payload(table, max_n=args.max, successes_only=args.successes_only)
        mesh = _mesh(args, json.loads(stored_id) if stored_id else None)
        return {"mesh": mesh, "grasps": grasps}, f"chunk {args.chunk.name}"
    from graspgrid.io.poses_io import load_pose_set

    if not args.object:
        raise SpecError("--poses needs --object REF (the object the poses are in the frame of)")
    if args.poses.suffix.lower() in (".parquet", ".pq"):
        from graspgrid.io.poses_io import read_pose_table

        grasps = viewer.table_payload(read_pose_table(args.poses), max_n=args.max, successes_only=args.successes_only)
    else:
        import numpy as np

        p, q, success = load_pose_set(args.poses)
        codes = np.full(len(p), viewer.LABEL_CODE["unsimulated"], np.uint8)
        if success is not None:
            codes = np.where(success, viewer.LABEL_CODE["success"], viewer.LABEL_CODE["failure"]).astype(np.uint8)
        grasps = viewer.grasp_payload(p, q, codes, max_n=args.max)
    return {"mesh": _mesh(args, None), "grasps": grasps}, f"poses {args.poses.name}"


def run(args: argparse.Namespace) -> int:
    from graspgrid.io.atomicfile import write_atomic

    payload, title = build_payload(args)
    if args.glb:
        target = args.glb
        data = viewer.glb_scene(payload["mesh"], payload["grasps"])
    else:
        target = args.out
        data = viewer.standalone_html(
            payload,
            three_js=ui_asset("vendor/three/three.module.min.js"),
            viewer_js=ui_asset("viewer.js"),
            title=f"graspgrid view: {title}",
        ).encode()
    target.parent.mkdir(parents=True, exist_ok=True)

    def write(fh) -> None:
        fh.write(data)

    write_atomic(target, write)
    g = payload["grasps"]
    print_json(
        {
            "out": str(target),
            "format": "glb" if args.glb else "html",
            "total": g["total"],
            "shown": g["shown"],
            "counts": g["counts"],
            "bytes": len(data),
        }
    )
    return 0
