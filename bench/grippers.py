"""Benchmark: one whole-grid job per gripper and YCB object through ``graspgrid run``, outcomes read back from Parquet.

For each gripper (default: every built-in; ``--grippers`` names built-ins or gripper files) and
object (default 025_mug and 004_sugar_box, from ``../shared/data/ycb`` or ``GRASPGRID_YCB_DIR``)
it runs the normal local path, a subprocess::

    graspgrid run --object ycb:<object> --step 0.02 --level 2 --gripper <gripper> --workers 2 --out <dir>

(the distributed scheduler on an embedded two-worker Ray: every pose filtered, the feasible ones
simulated with the default SimulationSpec), then reads the job's Parquet dataset back and counts

* ``poses`` (the grid), ``feasible`` and ``feasible_pct`` (of the poses),
* ``simulated``, ``success`` (``object_in_gripper``: held through both shakes), ``success_pct``
  (of the feasible poses), ``unstable`` (``sim_status == "unstable"``),
* ``wall_s`` (the whole subprocess, Ray start included) and ``job_s`` (the job itself).

A gripper the simulation cannot model (every failed chunk recorded ``LinkageSimulationUnsupported``
in the ledger: a linkage gripper without its linkage MJCF) is run again with ``--no-simulate``: its
row has the filter counts and ``"simulation": "unsupported"``, the simulation counts null. Every
gripper the simulation models reports ``"simulation": "ok"`` with its numbers.

Prints one JSON line per gripper x object and, last, one JSON summary line (``skipped`` when
no object's mesh is found); ``--table`` prints a markdown table just before it. Usage::

    .venv/bin/python bench/grippers.py [--grippers franka_panda,umi_gripper] [--objects 025_mug,004_sugar_box]
        [--step 0.02] [--level 2] [--workers 2] [--out DIR] [--table]

The full default run (4 grippers x 2 objects at 2 cm / L = 2) takes roughly 40 core-minutes; a quick check is
``--objects 025_mug --step 0.04 --level 1``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import pyarrow.compute as pc  # noqa: E402
import pyarrow.dataset as ds  # noqa: E402

from graspgrid.errors import SpecError, UnreadableMeshError  # noqa: E402
from graspgrid.grippers import (  # noqa: E402
    builtin_gripper,
    builtin_names,
    gripper_from_file,
    is_builtin,
)
from graspgrid.objects.catalog import ycb_mesh_path  # noqa: E402

UNSUPPORTED = "LinkageSimulationUnsupported"
COLUMNS = ("outcome", "sim_status", "object_in_gripper")


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def run_job(obj: str, gripper: str, args, out: Path, simulate: bool) -> tuple[subprocess.CompletedProcess, float]:
    """``graspgrid run`` of one object and gripper into store ``out``; (the finished process, wall seconds)."""
    cmd = [sys.executable, "-m", "cli.main", "run", "--object", f"ycb:{obj}", "--step", str(args.step), "--level", str(args.level)]
    cmd += ["--gripper", gripper, "--workers", str(args.workers), "--store", str(out)]
    if not simulate:
        cmd.append("--no-simulate")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    return proc, time.perf_counter() - t0


def _last_json(stdout: str) -> dict | None:
    for line in reversed(stdout.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    return None


def chunk_errors(store: Path, job_id: str | None) -> list[str]:
    """The errors the ledger recorded for the job's chunks (``"<Type>: <message>"``), failed chunks first."""
    from scheduler.ledger import Ledger

    ledger_path = store / "ledger.sqlite"
    if job_id is None or not ledger_path.is_file():
        return []
    ledger = Ledger(str(ledger_path))
    try:
        return [e.error for e in ledger.job_errors(job_id, limit=5) if e.error]
    finally:
        ledger.close()


def _unsupported(proc: subprocess.CompletedProcess, errors: list[str]) -> bool:
    """Did the job fail only because the simulation cannot model the gripper?"""
    if proc.returncode == 0:
        return False
    if errors:  # raised in the workers: every failed chunk names it
        return all(e.startswith(f"{UNSUPPORTED}:") for e in errors)
    return UNSUPPORTED in proc.stderr  # raised before any chunk ran


def read_counts(dataset: str | Path) -> dict:
    """Outcome and simulation counts of one job's Parquet dataset (rows: the feasible poses)."""
    table = ds.dataset(str(dataset), format="parquet", partitioning="hive").to_table(columns=list(COLUMNS))
    status = table.column("sim_status")
    held = table.column("object_in_gripper")
    return {
        "rows": table.num_rows,
        "feasible": int(pc.sum(pc.equal(table.column("outcome"), "feasible")).as_py() or 0),
        "simulated": table.num_rows - status.null_count,
        "success": int(pc.sum(pc.fill_null(held, False)).as_py() or 0),
        "unstable": int(pc.sum(pc.fill_null(pc.equal(status, "unstable"), False)).as_py() or 0),
    }


def bench_one(obj: str, gripper: str, args, out: Path) -> dict:
    """The result row of one gripper x object job (``error`` set if the job did not finish)."""
    row: dict = {"bench": "grippers", "gripper": gripper, "object": obj, "step": args.step, "level": args.level}
    try:
        desc = builtin_gripper(gripper) if is_builtin(gripper) else gripper_from_file(gripper)
        row.update(gripper_name=desc.name, gripper_hash=desc.content_hash(), kinematics=desc.kinematics)
    except SpecError as e:
        return {**row, "error": str(e)}
    store = out / f"{Path(gripper).stem}-{obj}"
    proc, wall = run_job(obj, gripper, args, store / "simulated", simulate=True)
    summary = _last_json(proc.stdout)
    errors = chunk_errors(store / "simulated", summary and summary.get("job_id"))
    simulation = "ok"
    if _unsupported(proc, errors):
        simulation = "unsupported"  # the chunks failed on building the model: get the filter counts alone
        proc, wall_filter = run_job(obj, gripper, args, store / "filtered", simulate=False)
        wall += wall_filter
        summary = _last_json(proc.stdout)
        errors = chunk_errors(store / "filtered", summary and summary.get("job_id"))
    if proc.returncode != 0 or summary is None:
        why = errors[0] if errors else (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        return {**row, "error": f"graspgrid run exited {proc.returncode}: {why}", "wall_s": round(wall, 1)}
    counts = read_counts(summary["results"])
    feasible, poses = counts["feasible"], int(summary["poses"])
    simulated = simulation == "ok"
    row.update(
        poses=poses,
        feasible=feasible,
        feasible_pct=round(100 * feasible / max(1, poses), 3),
        simulation=simulation,
        simulated=counts["simulated"] if simulated else None,
        success=counts["success"] if simulated else None,
        success_pct=round(100 * counts["success"] / max(1, feasible), 2) if simulated else None,
        unstable=counts["unstable"] if simulated else None,
        # the ledger's totals and the Parquet rows must agree (the rows are the feasible poses)
        consistent=bool(
            counts["rows"] == feasible == summary["counts"]["feasible"]
            and (not simulated or (counts["simulated"] == summary["simulated"] and counts["success"] == summary["sim_succeeded"]))
        ),
        wall_s=round(wall, 1),
        job_s=summary["seconds"],
        job_id=summary.get("job_id"),
    )
    return row


def markdown_table(rows: list[dict]) -> str:
    def cell(v, fmt="{:,}"):
        return "—" if v is None else fmt.format(v)

    lines = [
        "| gripper | object | poses | feasible | feasible % | simulated | success | success % of feasible | unstable | wall s |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['gripper']} | {r['object']} | error: {r['error']} | | | | | | | |")
            continue
        sim = r["simulation"] == "ok"
        lines.append(
            f"| {r['gripper']} | {r['object']} | {r['poses']:,} | {r['feasible']:,} | {r['feasible_pct']:.2f} | "
            + (f"{r['simulated']:,} | {r['success']:,} | {r['success_pct']:.1f} | {r['unstable']:,}" if sim else "unsupported | — | — | —")
            + f" | {r['wall_s']:.0f} |"
        )
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grippers", type=_csv, default=builtin_names(), help="comma-separated built-in names or gripper files")
    ap.add_argument("--objects", type=_csv, default=["025_mug", "004_sugar_box"], help="comma-separated YCB names")
    ap.add_argument("--step", type=float, default=0.02, help="lattice step [m] (default 0.02)")
    ap.add_argument("--level", type=int, default=2, help="SO(3) level (default 2)")
    ap.add_argument("--workers", type=int, default=2, help="Ray workers of each job (default 2)")
    ap.add_argument("--out", type=Path, default=None, help="keep the results stores here (default: a temporary directory)")
    ap.add_argument("--table", action="store_true", help="print a markdown table before the summary line")
    args = ap.parse_args()

    objects, missing = [], {}
    for name in args.objects:
        try:
            ycb_mesh_path(name)
            objects.append(name)
        except UnreadableMeshError as e:
            missing[name] = str(e)
            print(f"bench/grippers: skipping {name}: {e}", file=sys.stderr)
    if not objects:
        print(json.dumps({"bench": "grippers", "skipped": "no YCB object mesh found", "missing": missing}, sort_keys=True))
        return 0

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-grippers-") as tmp:
        out = args.out or Path(tmp)
        rows = []
        for gripper in args.grippers:
            for obj in objects:
                row = bench_one(obj, gripper, args, out)
                print(json.dumps(row, sort_keys=True), flush=True)
                rows.append(row)
    if args.table:
        print(markdown_table(rows))
    keys = ("feasible_pct", "simulation", "success_pct", "unstable", "wall_s", "error")
    summary = {
        "bench": "grippers",
        "step": args.step,
        "level": args.level,
        "objects": objects,
        "missing": missing,
        "grippers": args.grippers,
        "results": {f"{r['gripper']}/{r['object']}": {k: r[k] for k in keys if k in r} for r in rows},
        "all_consistent": all(r.get("consistent", False) for r in rows),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(summary, sort_keys=True))
    return 1 if any("error" in r for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
