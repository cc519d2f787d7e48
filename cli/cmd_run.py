"""``graspgrid run``: the built-in default job, and ``graspgrid fetch-ycb``.

The default job grids the built-in 5 x 5 x 10 cm box at 2 cm / L = 1 (576
orientations), filters every pose and simulates the feasible ones in MuJoCo with the
default :class:`~graspgrid.simulation.SimulationSpec`, and runs it through the distributed scheduler (``scheduler/``) on an
embedded local Ray of two workers — the same ledger, dispatch loop, worker task
and results store the REST controller uses — showing progress, then prints a
summary and where the results are: ``<store>/jobs/<job id>/dataset`` (a Parquet
dataset) and ``<store>/jobs/<job id>/manifest.json``. The job ledger is ``--ledger``, by
default ``<store>/ledger.sqlite`` (the default of ``graspgrid evaluate`` and, on a local
store, of ``graspgrid serve`` too). ``--in-process`` runs the same chunks in this process
with no Ray and no ledger (for comparison and debugging), writing the chunk files under
``<store>/object_id=<id>/grid_hash=<hash>/``. ``--out`` is the deprecated spelling of
``--store``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console

from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import CACHE_YCB, YCB_VIDEO_OBJECTS
from graspgrid.simulation.spec import SimulationSpec

from .common import add_grid_args, add_ledger_arg, add_object_args, add_store_arg, ledger_path, object_from_args, print_json, spec_from_args
from .progress import QUIET_NOOP_HELP, CommandProgress, add_quiet_arg, stderr_console


def register(sub) -> None:
    p = sub.add_parser("run", help="run the default job (built-in box, coarse grid) and print a summary")
    add_object_args(p, required=False)
    p.set_defaults(object="builtin:box")
    add_grid_args(p, step=0.02, level=1, chunk_size=4096)
    p.add_argument("--no-simulate", action="store_true", help="filter only: skip the MuJoCo simulation")
    add_store_arg(p, deprecated=("--out",))
    add_ledger_arg(p)
    p.add_argument("--workers", type=int, default=2, help="Ray workers (CPUs) of the embedded local Ray (default 2)")
    p.add_argument("--ray-address", default=None, help="run on this Ray cluster instead of an embedded one")
    p.add_argument("--in-process", action="store_true", help="no Ray: process the chunks in this process")
    add_quiet_arg(p)
    p.set_defaults(func=run)

    p = sub.add_parser("fetch-ycb", help="download YCB object meshes into the local YCB directory")
    p.add_argument("names", nargs="*", help=f"object names (default: the paper's 21, e.g. {YCB_VIDEO_OBJECTS[13]})")
    p.add_argument("--dest", type=Path, default=CACHE_YCB, help=f"destination (default {CACHE_YCB})")
    add_quiet_arg(p, help=QUIET_NOOP_HELP)
    p.set_defaults(func=run_fetch)


def run(args: argparse.Namespace) -> int:
    from graspgrid.io.results_store import ResultsStore

    console = stderr_console(args.quiet)
    obj = object_from_args(args)
    store = ResultsStore(args.store)
    spec, grippers = spec_from_args(args, None if args.in_process else store)  # a gripper file: saved in the store for the workers
    # the simulation's object density is the one --density gives the object (it was the spec's 150 whatever --density said)
    simulation = None if args.no_simulate else SimulationSpec(gripper=spec.gripper, density=obj.mass_properties.density).to_dict()
    if args.in_process:
        return _run_in_process(console, obj, spec, Path(args.store), simulation, grippers)

    from scheduler.jobs import register_object, submit_job
    from scheduler.ledger import Ledger

    from .scheduled import run_scheduled

    path = ledger_path(args)
    path.parent.mkdir(parents=True, exist_ok=True)
    ledger = Ledger(str(path), owner=True)  # one dispatcher per ledger
    try:
        register_object(ledger, store, obj)
        job, _ = submit_job(
            ledger, GridJobSpec(obj.object_id, spec, SimulationSpec.from_dict(simulation) if simulation else None), grippers=grippers
        )
        j, info, wall = run_scheduled(
            ledger,
            store,
            job.job_id,
            console,
            ray_address=args.ray_address,
            workers=args.workers,
            label="run",
            quiet=args.quiet,
            headline=lambda info: (
                f"[bold]graspgrid run[/]: {obj.name} ({obj.object_id}), {job.total_poses:,} poses in "
                f"{job.num_chunks} chunks on Ray ({info['mode']}, {info['cpus']} CPUs), job {job.job_id}"
            ),
        )
    finally:
        ledger.close()  # releases the owner lock
    totals = {"feasible": j.feasible, "collision": j.collision, "empty": j.empty}
    dataset = Path(store.dataset_dir(j.job_id))
    console.print(
        f"{j.state} in {wall:.1f} s: {j.chunks_done}/{j.num_chunks} chunks, {j.feasible:,} feasible "
        f"({100 * j.feasible / max(1, j.poses_done):.2f} %), {j.collision:,} collision, {j.empty:,} empty"
        + (
            f"; simulated {j.simulated:,}, held through shaking {j.sim_succeeded:,} ({100 * j.sim_succeeded / max(1, j.simulated):.1f} %)"
            if simulation
            else ""
        )
        + (f", {j.chunks_failed} chunks FAILED: {j.error}" if j.chunks_failed else "")
        + f"\nresults: {dataset}\nmanifest: {dataset.parent / 'manifest.json'}"
    )
    print_json(
        {
            "job_id": j.job_id,
            "state": j.state,
            "object": obj.name,
            "object_id": obj.object_id,
            "grid_hash": spec.content_hash(),
            "grid": spec.to_dict(),
            "poses": j.poses_done,
            "chunks": j.num_chunks,
            "chunks_failed": j.chunks_failed,
            "counts": totals,
            "rows": j.rows,
            "seconds": round(wall, 3),
            "simulated": j.simulated,
            "sim_succeeded": j.sim_succeeded,
            "simulation": simulation,
            "workers": info["cpus"],
            "results": str(dataset),
            "manifest": str(dataset.parent / "manifest.json"),
        }
    )
    return 0 if j.state == "succeeded" else 1


def _run_in_process(console: Console, obj, spec, out: Path, simulation: dict | None, grippers) -> int:
    from graspgrid.pipeline import ChunkProcessor

    proc = ChunkProcessor(obj, spec, sim_spec=None if simulation is None else SimulationSpec.from_dict(simulation), grippers=grippers)
    n = proc.plan.num_chunks
    totals = {"feasible": 0, "empty": 0, "collision": 0}
    t0 = time.perf_counter()
    with CommandProgress("run (in-process)", n, quiet=console.quiet) as progress:
        simulated = succeeded = 0
        for k in range(n):
            s = proc.process(k, out)
            for key, v in s.counts.items():
                totals[key] += v
            simulated, succeeded = simulated + s.simulated, succeeded + s.succeeded
            progress.advance()
    wall = time.perf_counter() - t0
    where = (out / f"object_id={obj.object_id}" / f"grid_hash={spec.content_hash()}").resolve()
    console.print(f"done in {wall:.1f} s: {totals['feasible']:,} feasible, {simulated:,} simulated, {succeeded:,} held\nresults: {where}")
    print_json(
        {
            "object": obj.name,
            "object_id": obj.object_id,
            "grid_hash": spec.content_hash(),
            "grid": spec.to_dict(),
            "poses": sum(totals.values()),
            "chunks": n,
            "counts": totals,
            "seconds": round(wall, 3),
            "simulated": simulated,
            "sim_succeeded": succeeded,
            "results": str(where),
        }
    )
    return 0


def run_fetch(args: argparse.Namespace) -> int:
    from graspgrid.objects.ycb import fetch_ycb

    for name in args.names or YCB_VIDEO_OBJECTS:
        print(fetch_ycb(name, args.dest))
    return 0
