"""``graspgrid evaluate``: score a sampler against a finished reference job, as an evaluation job on Ray.

``graspgrid evaluate --job REF --store DIR [--ledger PATH] --sampler S --n N ...``: the reference
``--job`` is a succeeded grid job of results store ``--store`` recorded in ``--ledger``
(default ``<store>/ledger.sqlite``, where ``graspgrid run --store DIR`` and, on a local
store, ``graspgrid serve`` put it; its job id is in their summaries). The evaluation runs
through the same scheduler and workers (:mod:`scheduler.evaluations`, :mod:`workers.eval_task`)
on an embedded two-worker Ray or ``--ray-address``, and writes under
``<store>/jobs/<evaluation id>/``: ``dataset/`` (the samples, Parquet, chunk schema) and
``evaluation/curves.json``, ``coverage.png`` (Fig. 4 style), ``missed.parquet``.
``--omega`` (``paper`` by default, ``graspgrid-v1``, or rad/m) is ρ's weight, part of the
evaluation spec; ``<x>mm`` ε values are converted under it (:mod:`cli.cmd_coverage`);
without ``--eps`` the radii are 1× and 2× the reference's resolution
(:func:`graspgrid.scoring.evaluation.default_eps`, as ``graspgrid coverage``). ``POST /v1/evaluations``
is the same over REST. Deprecated spellings: ``--reference-job`` (``--job``), ``--out``
(``--store``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from graspgrid.errors import SpecError
from graspgrid.scoring.evaluation import sampler_label
from graspgrid.scoring.evaluation_spec import EvaluationJobSpec, EvaluationSpec
from graspgrid.scoring.metrics import omega_value, to_mm_deg

from .cmd_coverage import EPS_FROM_REFERENCE, add_metric_args, parse_eps
from .cmd_sample import add_sampler_args, parse_params
from .common import DEFAULT_GRIPPER, add_job_arg, add_ledger_arg, add_store_arg, gripper_from_args, ledger_path, print_json
from .progress import add_quiet_arg, stderr_console


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="evaluate a sampler against a finished reference job (coverage curves)")
    add_job_arg(p, "the reference: id of a succeeded grid job in --store (and --ledger)", deprecated=("--reference-job",))
    add_sampler_args(p)
    p.add_argument("--n", type=int, required=True, help="budget: feasible samples to draw")
    p.add_argument("--chunk-samples", type=int, default=1000, help="feasible samples per chunk / Ray task (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="random seed; chunk k draws from stream (seed, k)")
    add_metric_args(p, eps_default=EPS_FROM_REFERENCE)
    p.add_argument("--missed", type=int, default=20, help="list this many farthest reference grasps (default 20)")
    p.add_argument("--no-simulate", action="store_true", help="do not simulate the samples (no precision)")
    p.add_argument(
        "--gripper",
        default=DEFAULT_GRIPPER,
        metavar="NAME|FILE",
        help=f"gripper of the samples: the reference's (default {DEFAULT_GRIPPER})",
    )
    add_store_arg(p, help="results store holding the reference job (default ./results)", deprecated=("--out",))
    add_ledger_arg(p)
    p.add_argument("--workers", type=int, default=2, help="Ray workers of the embedded local Ray (default 2)")
    p.add_argument("--ray-address", default=None, help="run on this Ray cluster instead of an embedded one")
    add_quiet_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from graspgrid.io.results_store import ResultsStore
    from scheduler.evaluations import submit_evaluation
    from scheduler.ledger import Ledger

    from .scheduled import run_scheduled

    parse_params(args.param, args.sampler)  # checked before opening the ledger
    params = dict(p.split("=", 1) for p in args.param)  # as written: the spec keeps 'pi/6' as the label
    params = {k.strip(): v.strip() for k, v in params.items()}
    omega = omega_value(args.omega)
    eps = [parse_eps(e, omega) for e in args.eps] if args.eps else None  # None: from the reference's resolution
    robust = None if args.robust_eps is None else {"eps": parse_eps(args.robust_eps, omega), "gamma": args.gamma}
    spec = EvaluationSpec.from_request(
        {
            "sampler": args.sampler,
            "params": params,
            "n": args.n,
            "chunk_samples": args.chunk_samples,
            "seed": args.seed,
            "eps": eps,
            "robust": robust,
            "missed_k": args.missed,
            "simulate": False if args.no_simulate else None,
            "gripper": gripper_from_args(args)[0],  # a gripper file: its id (the reference's run stored it)
            "omega": omega,
        }
    )
    path = ledger_path(args)
    if not path.is_file():
        if args.ledger:
            raise SpecError(f"no ledger at {path}: name the ledger that holds the reference job")
        raise SpecError(
            f"no ledger.sqlite in {args.store}: run the reference job with this store first "
            f"(graspgrid run --store {args.store}) or name its ledger with --ledger"
        )
    console = stderr_console(args.quiet)
    ledger, store = Ledger(str(path), owner=True), ResultsStore(args.store)  # one dispatcher per ledger
    try:
        job, _ = submit_evaluation(ledger, store, args.job, spec)
        ev = EvaluationJobSpec.from_dict(job.spec).evaluation  # canonical params, simulate and eps resolved
        label = sampler_label(ev.sampler, dict(ev.params), dict(ev.param_labels))
        j, _info, wall = run_scheduled(
            ledger,
            store,
            job.job_id,
            console,
            ray_address=args.ray_address,
            workers=args.workers,
            label="evaluate",
            quiet=args.quiet,
            headline=lambda info: (
                f"[bold]graspgrid evaluate[/]: {label} × {ev.n:,} samples in "
                f"{ev.num_sample_chunks} chunks vs reference {args.job} on Ray ({info['mode']}, "
                f"{info['cpus']} CPUs), evaluation {job.job_id}"
            ),
        )
    finally:
        ledger.close()  # releases the owner lock
    out = {
        "evaluation_id": j.job_id,
        "state": j.state,
        "reference_job_id": args.job,
        "sampler": ev.sampler,
        "params": dict(ev.params),
        "n": ev.n,
        "label": label,
        "omega": ev.omega,
        "eps": list(ev.eps or ()),
        "eps_mm_deg": [float(to_mm_deg(e, ev.omega)) for e in ev.eps or ()],
        "eps_source": ev.eps_source or "given",
        "spec_hash": ev.content_hash(),
        "seconds": round(wall, 3),
        "error": j.error,
    }
    if j.state == "succeeded":
        curves = json.loads(store.read_eval_file(j.job_id, "curves.json"))
        base = Path(store.job_dir(j.job_id))
        out.update(
            {
                "cov1": {e: v[-1] for e, v in curves["coverage"].items()},
                "cov2": curves.get("cov2"),
                "cov3": curves.get("cov3"),
                "robust_coverage": {e: v[-1] for e, v in curves["robust_coverage"].items()} if curves["robust_coverage"] else None,
                "precision": curves["precision"][-1] if curves["precision"] else None,
                "grid_precision": curves["grid_precision"][-1],
                "references": curves["references"],
                "attempts": curves["attempts"],
                "cpu_seconds": curves["cpu_seconds"][-1],
                "curves": str(base / "evaluation" / "curves.json"),
                "plot": str(base / "evaluation" / "coverage.png"),
                "missed": str(base / "evaluation" / "missed.parquet"),
                "samples": str(base / "dataset"),
            }
        )
        console.print(
            f"{j.state} in {wall:.1f} s: cov1 {out['cov1']}, precision {out['precision']}\n"
            f"ε {', '.join(f'{e:.3g}' for e in out['eps_mm_deg'])} mm-deg ({out['eps_source']})\ncurves: {out['curves']}\nplot: {out['plot']}"
        )
    else:
        console.print(f"[red]{j.state}[/] in {wall:.1f} s: {j.error}")
    print_json(out)
    return 0 if j.state == "succeeded" else 1
