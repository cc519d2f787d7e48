"""``graspgrid export``: a finished job's grasps as an ACRONYM h5, a GraspGen JSON or an npz file.

``graspgrid export --job JOB --format acronym|graspgen|npz --out PATH [--store DIR] [--ledger PATH]``
reads the job's manifest (``jobs/<JOB>/manifest.json``, written when the job finishes) and its
committed chunk files from the results store, and writes the file atomically (refusing
an existing one unless ``--force``). Selection: ``--successes-only`` (held through
shaking), ``--include-unsimulated`` (also feasible poses with no simulation, labels -1),
``--max N --seed S`` (a deterministic subsample). Progress over the chunk files on stderr
(:mod:`cli.progress`: a bar on a terminal, else a line per ~5 %; ``-q/--quiet``: none); a JSON
summary on stdout. The ledger (default ``<store>/ledger.sqlite``) is read only to tell an
unfinished job from an unknown one. Formats: :mod:`graspgrid.io.export`; ``graspgrid coverage``
reads every one of them back. ``export JOB`` (the job id as a positional) is the deprecated
spelling of ``--job JOB``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from graspgrid.errors import SpecError
from graspgrid.io.export import FORMATS, QUALITY_SOURCE, ExportOptions

from .common import add_job_arg, add_ledger_arg, add_legacy_positional, add_store_arg, default_ledger, print_json
from .progress import add_quiet_arg


class UnknownJobError(SpecError):
    """No job of that id in the results store."""


def register(sub) -> None:
    p = sub.add_parser("export", help="export a job's grasps (ACRONYM h5, GraspGen JSON, npz)")
    add_job_arg(p, "id of a finished grid job (32 hex digits)")
    add_legacy_positional(p, "job", "export JOB", "--job JOB")
    p.add_argument("--format", required=True, choices=sorted(FORMATS), help="output format")
    p.add_argument("--out", type=Path, required=True, help="output file")
    add_store_arg(p)
    add_ledger_arg(p, help="ledger, read to tell an unfinished job (default <store>/ledger.sqlite)")
    p.add_argument("--successes-only", action="store_true", help="only grasps held through shaking")
    p.add_argument("--include-unsimulated", action="store_true", help="also feasible poses that were not simulated (label -1, motions NaN)")
    p.add_argument("--max", type=int, default=None, metavar="N", help="at most N grasps, drawn at random (see --seed)")
    p.add_argument("--seed", type=int, default=0, help="seed of the --max subsample (default 0)")
    p.add_argument(
        "--quality-source", default=QUALITY_SOURCE, help=f"ACRONYM grasps/qualities/<source> group name (default {QUALITY_SOURCE})"
    )
    p.add_argument(
        "--no-flex-alias",
        action="store_true",
        help="ACRONYM: do not also link the labels as grasps/qualities/flex (what ACRONYM tools read)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    add_quiet_arg(p, help="no progress lines (warnings and errors still print)")
    p.set_defaults(func=run)


def job_manifest(store, job_id: str, ledger: str | None = None) -> dict:
    """The finished job's manifest; UnknownJobError / SpecError (not finished, not a grid job) otherwise.

    ``ledger``: the ledger to ask about a job with no manifest yet (default the store's, ``<store>/ledger.sqlite``)."""
    from graspgrid.errors import ChunkFileError
    from graspgrid.io.object_store import check_id

    try:
        check_id("job id", job_id)
    except ChunkFileError:
        raise UnknownJobError(f"unknown job {job_id!r}: not a job id") from None
    try:
        m = store.read_manifest(job_id)
    except FileNotFoundError:
        state = _ledger_state(store, job_id, ledger)
        if state is None and store.list_chunk_files(job_id):
            state = "running"
        if state is not None:
            raise SpecError(f"job {job_id} has not finished ({state}): export it when it is done") from None
        raise UnknownJobError(f"unknown job {job_id!r}: not in the results store {store.display_uri}") from None
    if (m.get("spec") or {}).get("kind") == "evaluation" or "grid" not in (m.get("spec") or {}):
        raise SpecError(f"{job_id} is an evaluation, not a grid job: its samples are in its dataset and missed.parquet")
    return m


def _ledger_state(store, job_id: str, ledger: str | None = None) -> str | None:
    """The job's state in ``ledger`` (default the store's own, ``<store>/ledger.sqlite``, local stores), or None."""
    path = Path(ledger) if ledger else (default_ledger(store.root) if store.is_local else None)
    if path is None or not path.is_file():
        return None
    from scheduler.ledger import Ledger

    db = Ledger(str(path))
    try:
        job = db.get_job(job_id)
    finally:
        db.close()
    return None if job is None else job.state


def options_from_args(args) -> ExportOptions:
    return ExportOptions(
        successes_only=args.successes_only,
        include_unsimulated=args.include_unsimulated,
        max_grasps=args.max,
        seed=args.seed,
        quality_source=args.quality_source,
        flex_alias=not args.no_flex_alias,
    )


def run(args: argparse.Namespace) -> int:
    from graspgrid.io.export import ExportObject, chunk_dataset, export_grasps
    from graspgrid.io.object_store import load_stored_object
    from graspgrid.io.results_store import ResultsStore

    options = options_from_args(args)
    store = ResultsStore(args.store)
    m = job_manifest(store, args.job, ledger=args.ledger)
    spec = m["spec"]
    if spec.get("simulation") is None and args.successes_only:
        raise SpecError(f"job {args.job} was not simulated, so it has no successes to export (drop --successes-only)")
    if m["state"] != "succeeded":
        print(
            f"graspgrid export: warning: job {args.job} ended {m['state']}: exporting its "
            f"{m['chunks_committed']} of {m['num_chunks']} committed chunks",
            file=sys.stderr,
        )
    obj = ExportObject.from_object(load_stored_object(store, spec["object_id"]), spec.get("simulation"))
    base = store.dataset_dir(args.job)
    dataset = chunk_dataset(store.fs, [f"{base}/{c['relpath']}" for c in m["chunks"]])
    summary = export_grasps(
        dataset,
        args.format,
        args.out,
        obj,
        simulation_spec=spec.get("simulation"),
        grid_spec=spec["grid"],
        job_id=args.job,
        options=options,
        overwrite=args.force,
        progress=None if args.quiet else _progress_bar(),
    )
    print_json({**summary.to_dict(), "job_id": args.job, "job_state": m["state"]})
    return 0


def _progress_bar():
    """progress(done, total, rows) for export_grasps, shown by :class:`cli.progress.CommandProgress`."""
    from .progress import CommandProgress

    bar: CommandProgress | None = None

    def progress(done: int, total: int, rows: int) -> None:
        nonlocal bar
        if bar is None:
            bar = CommandProgress("export", total).__enter__()
        bar.update(done, note=f"{rows:,} grasps", total=total)
        if done >= total:
            bar.__exit__(None, None, None)

    return progress
