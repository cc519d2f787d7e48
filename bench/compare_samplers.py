"""Compare every sampler configuration on several YCB objects against a coarse dense reference.

Per object:

1. **Reference**: the dense grid at ``--step`` / ``--level`` (default 2 cm / L = 2, 4,608
   orientations), filtered and simulated in MuJoCo by the project's own distributed path,
   ``graspgrid run --object REF --step S --level L --out <work>/<name>/store`` (embedded
   two-worker Ray through the real scheduler). A finished reference (``run_summary.json``
   with state ``succeeded`` and the same step / level) is reused, so the script is
   resumable; an unfinished one is removed and recomputed.
2. The successful grid grasps R are read with :func:`graspgrid.reference.load_reference`.
3. Every configuration of :data:`graspgrid.samplers.CONFIGURATIONS` (plus Sobol variants of
   ``uniform`` and ``antipodal(pi/6,0)``, ``--no-sobol`` to skip) is evaluated with
   :func:`graspgrid.evaluation.evaluate_sampler` (an ``EvaluationSpec`` with ``simulate=True``; the default
   :class:`~graspgrid.simulation.SimulationSpec`, the one the reference job used) on ``--n``
   feasible samples. Configurations run in up to ``--jobs`` (default 2) processes, one
   thread each; each finished evaluation is cached under ``<work>/<name>/eval/``
   (resumable). The sampler's own rate (feasible samples per CPU-second) counts sampling +
   filtering only (``sampling_cpu_seconds``); the simulation's CPU time is reported apart.
4. Written under ``--docs``: ``results.json`` (every evaluation's ``to_dict()`` plus the
   reference statistics and the run's settings), ``table.md`` (one row per object ×
   sampler), ``<name>.png`` per object (:func:`graspgrid.evaluation.plot_curves`, Fig. 4
   style, at the middle ε; its CPU axis includes the simulation) and ``all_objects.png``
   (coverage vs samples, coverage vs the sampler's CPU-seconds without simulation,
   simulated precision vs samples; one row per object).

Objects: ``ycb:NAME``, ``builtin:box``, or a bare ``NAME`` meaning ``ycb:NAME``. YCB meshes
are looked up where ``graspgrid`` looks (``$GRASPGRID_YCB_DIR``, ``../shared/data/ycb``,
``~/.cache/graspgrid/ycb``); if one is missing the script exits with status 2 and says to
run ``graspgrid fetch-ycb <names>``.

ε in ρ's unit, rad, under ρ's weight ``--omega`` (default ``paper``: π/360 rad per mm, 1 mm ≙ a
1° rotation; ``graspgrid-v1``: π/180 rad per mm, the weight docs/sampler_comparison.md was
recorded with) (``--eps`` in "mm-deg" under that ω, default 10, 20, 30);
``--robust-eps`` (default 10 mm-deg) and ``--gamma`` (default 0.5) define robust_{ε,γ}(R);
robust coverage is cov1 against that set at each ε.

Tiny end-to-end check (about a minute)::

    python bench/compare_samplers.py --objects builtin:box --step 0.03 --level 1 --n 100 \
        --out /tmp/cs --docs /tmp/cs/docs

Last line of stdout: one JSON object (where the outputs are, wall time).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import json
import math
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from types import SimpleNamespace

DEFAULT_OBJECTS = "025_mug,004_sugar_box,011_banana"
SOBOL_VARIANTS = ("uniform", "antipodal(pi/6,0)")
RESULTS_JSON_LIMIT = 2_000_000  # bytes; missed-grasp lists are trimmed beyond this


def die(message: str, code: int = 2) -> None:
    """Exit with ``message`` on stderr: 2 for bad input / missing data, 1 for a failed reference job."""
    print(message, file=sys.stderr, flush=True)
    sys.exit(code)


# ----------------------------------------------------------------------------- objects


def parse_objects(text: str) -> list[str]:
    refs = []
    for tok in (t.strip() for t in text.split(",")):
        if not tok:
            continue
        refs.append(
            tok
            if (
                tok.startswith("ycb:") or tok.startswith("builtin:") or "/" in tok or tok.endswith((".obj", ".stl", ".ply", ".glb", ".off"))
            )
            else f"ycb:{tok}"
        )
    if not refs:
        die("compare_samplers: --objects is empty")
    return refs


def object_name(ref: str) -> str:
    if ref.startswith(("ycb:", "builtin:")):
        return ref.replace(":", "_") if ref.startswith("builtin:") else ref.split(":", 1)[1]
    return Path(ref).stem


def check_objects(refs: list[str]) -> None:
    """Exit 2 with a clear message when a YCB mesh is missing."""
    from graspgrid.catalog import SHARED_YCB, ycb_dirs, ycb_mesh_path
    from graspgrid.errors import UnreadableMeshError

    missing = []
    for ref in refs:
        if ref.startswith("ycb:"):
            try:
                ycb_mesh_path(ref.split(":", 1)[1])
            except UnreadableMeshError:
                missing.append(ref.split(":", 1)[1])
        elif not ref.startswith("builtin:") and not Path(ref).is_file():
            die(f"compare_samplers: mesh file {ref} not found")
    if missing:
        shared = "" if SHARED_YCB.parent.is_dir() else f" ({SHARED_YCB.parent} does not exist)"
        die(
            f"compare_samplers: YCB mesh(es) not found: {', '.join(missing)}{shared}; searched "
            f"{', '.join(str(d) for d in ycb_dirs())}.\nRun `graspgrid fetch-ycb {' '.join(missing)}` "
            "(or set GRASPGRID_YCB_DIR) and start again."
        )


# ----------------------------------------------------------------------------- reference


def _graspgrid_cmd() -> list[str]:
    exe = Path(sys.executable).parent / "graspgrid"
    if exe.is_file():
        return [str(exe)]
    found = shutil.which("graspgrid")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from cli.main import main; sys.exit(main())"]


def _summary_ok(path: Path, step: float, level: int, object_id: str) -> dict | None:
    if not path.is_file():
        return None
    try:
        s = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    g = s.get("grid", {})
    if (
        s.get("state") != "succeeded"
        or s.get("object_id") != object_id
        or not math.isclose(float(g.get("step", -1)), step)
        or int(g.get("so3_level", -1)) != level
        or not s.get("simulation")
        or not Path(s.get("results", "")).is_dir()
    ):
        return None
    return s


def ensure_reference(ref: str, work: Path, step: float, level: int, workers: int, name: str) -> dict:
    """The finished reference job's summary (graspgrid run's last JSON line), computing it if needed."""
    from graspgrid.catalog import resolve_object

    object_id = resolve_object(ref).object_id
    d = work / name
    summary_path = d / "run_summary.json"
    s = _summary_ok(summary_path, step, level, object_id)
    if s is not None:
        print(f"[reference] {ref}: reusing {s['results']} ({s['poses']:,} poses, {s['seconds']:.0f} s)", flush=True)
        s["reused"] = True
        return s
    store = d / "store"
    if store.exists():  # an unfinished earlier attempt of this script: start over
        shutil.rmtree(store)
    d.mkdir(parents=True, exist_ok=True)
    cmd = _graspgrid_cmd() + [
        "run",
        "--object",
        ref,
        "--step",
        repr(step),
        "--level",
        str(level),
        "--workers",
        str(workers),
        "--out",
        str(store),
    ]
    print(f"[reference] {ref}: {' '.join(cmd)}", flush=True)
    t0 = time.perf_counter()
    with open(d / "run.log", "w") as log:
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=log, text=True)
    (d / "run.stdout").write_text(proc.stdout)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if proc.returncode != 0 or not lines:
        die(f"compare_samplers: `{' '.join(cmd)}` failed with status {proc.returncode}; see {d / 'run.log'}", 1)
    s = json.loads(lines[-1])
    summary_path.write_text(json.dumps(s) + "\n")
    s = _summary_ok(summary_path, step, level, object_id)
    if s is None:
        die(f"compare_samplers: the reference job of {ref} did not succeed; see {d / 'run.log'}", 1)
    print(
        f"[reference] {ref}: {s['poses']:,} poses, {s['counts']['feasible']:,} feasible, "
        f"{s['sim_succeeded']:,} held, {time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    s["reused"] = False
    return s


# ----------------------------------------------------------------------------- evaluation (worker side)

_CACHE: dict = {}


def _load(ref: str, dataset: str):
    from graspgrid.catalog import resolve_object
    from graspgrid.reference import load_reference

    if _CACHE.get("key") != (ref, dataset):
        _CACHE.clear()
        _CACHE.update(key=(ref, dataset), obj=resolve_object(ref), reference=load_reference(dataset))
    return _CACHE["obj"], _CACHE["reference"]


def evaluate_one(task: dict) -> dict:
    """Run one (object, configuration) through evaluate_sampler with simulation; a JSON-able dict."""
    from graspgrid.evaluation import evaluate_sampler
    from graspgrid.evaluation_spec import EvaluationSpec, RobustSpec

    t0 = time.perf_counter()
    obj, reference = _load(task["ref"], task["dataset"])
    spec = EvaluationSpec(
        sampler=task["sampler"],
        params=task["params"],
        n=task["n"],
        seed=task["seed"],
        eps=task["eps"],
        simulate=True,
        robust=RobustSpec(eps=task["robust_eps"], gamma=task["gamma"]),
        omega=task["omega"],
    )
    ev = evaluate_sampler(obj, reference, spec, workers=1)
    d = ev.to_dict()
    total_cpu = float(d["cpu_seconds"][-1])  # the last checkpoint is n: sampling + filtering + simulation
    samp = d.get("sampling_cpu_seconds")
    sampling_cpu = float(samp[-1]) if samp else None
    d.update(
        label=task["label"],
        object=task["name"],
        n=task["n"],
        sampling_cpu_s=None if sampling_cpu is None else round(sampling_cpu, 4),
        total_cpu_s=round(total_cpu, 3),
        sim_cpu_s=None if sampling_cpu is None else round(total_cpu - sampling_cpu, 3),
        feasible_per_cpu_s=task["n"] / max(sampling_cpu if sampling_cpu is not None else total_cpu, 1e-9),
        attempts_per_feasible=ev.attempts / task["n"],
        wall_s=round(time.perf_counter() - t0, 2),
    )
    return d


# ----------------------------------------------------------------------------- outputs


def _eps_key(e: float) -> str:
    return f"{e:.6g}"


def _as_eval(d: dict) -> SimpleNamespace:
    """Enough of an Evaluation for plot_curves, from its to_dict()."""
    from graspgrid.metrics import OMEGA_GRASPGRID_V1

    return SimpleNamespace(
        sampler=d["sampler"],
        params=d["params"],
        checkpoints=d["checkpoints"],
        cpu_seconds=d["cpu_seconds"],
        coverage=d["coverage"],
        omega=d.get("omega", OMEGA_GRASPGRID_V1),
    )  # curves without omega predate it


def _fmt(v, pct=True, nd=1):
    if v is None:
        return "–"
    return f"{100 * v:.{nd}f}" if pct else f"{v:.{nd}f}"


def write_table(path: Path, objects: list[dict], evals: dict, eps_mm: list[float], robust_mm: float, gamma: float, omega: float) -> str:
    from graspgrid.metrics import mm_deg, omega_name

    eps_keys = [_eps_key(mm_deg(e, omega)) for e in eps_mm]
    mid = eps_keys[len(eps_keys) // 2]
    head = (
        ["object", "sampler", "feasible samples / CPU-s", "attempts / feasible"]
        + [f"cov1 ε={e:g} (%)" for e in eps_mm]
        + [f"robust cov ε={eps_mm[len(eps_mm) // 2]:g} (%)", "precision sim (%)", "grid precision (%)"]
    )
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join(["---"] * 2 + ["---:"] * (len(head) - 2)) + " |"]
    for o in objects:
        for label, d in evals[o["name"]].items():
            row = [o["name"], f"`{label}`", f"{d['feasible_per_cpu_s']:,.0f}", f"{d['attempts_per_feasible']:,.1f}"]
            row += [_fmt(d["coverage"][k][-1]) for k in eps_keys]
            rc = d.get("robust_coverage")
            row += [_fmt(rc[mid][-1]) if rc else "–", _fmt(d["precision"][-1] if d["precision"] else None), _fmt(d["grid_precision"][-1])]
            lines.append("| " + " | ".join(row) + " |")
    n = next(iter(next(iter(evals.values())).values()))["n"]
    note = (
        f"\nFinal values at N = {n:,} feasible samples per sampler. ε in mm-deg (ρ in rad, ω = {omega_name(omega) or f'{omega:g} rad/m'}); robust "
        f"coverage is cov1 at ε = {eps_mm[len(eps_mm) // 2]:g} against robust_{{ε={robust_mm:g}, γ={gamma:g}}}(R). "
        "Feasible samples / CPU-s counts sampling + filtering only (one thread).\n\n"
        "| object | grid poses | feasible | held in simulation (R) | robust set | reference wall s |\n"
        "| --- | ---: | ---: | ---: | ---: | ---: |\n"
    )
    for o in objects:
        any_d = next(iter(evals[o["name"]].values()))
        note += (
            f"| {o['name']} | {o['poses']:,} | {o['feasible']:,} ({100 * o['feasible'] / o['poses']:.2f} %) | "
            f"{o['sim_succeeded']:,} ({100 * o['sim_succeeded'] / max(1, o['feasible']):.1f} % of feasible) | "
            f"{any_d['robust_set_size']:,} | {o['seconds']:.0f} |\n"
        )
    text = "\n".join(lines) + "\n" + note
    path.write_text(text)
    return text


def plot_all(path: Path, objects: list[dict], evals: dict, key: str, eps_label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(objects), 3, figsize=(15, 3.6 * len(objects)), squeeze=False)
    for r, o in enumerate(objects):
        for i, (label, d) in enumerate(evals[o["name"]].items()):
            style = dict(marker="o", ms=3, label=label, color=f"C{i % 10}", ls="--" if "sobol" in label else "-")
            axes[r, 0].plot(d["checkpoints"], d["coverage"][key], **style)
            axes[r, 1].plot([max(c, 1e-6) for c in (d.get("sampling_cpu_seconds") or d["cpu_seconds"])], d["coverage"][key], **style)
            if d["precision"]:
                axes[r, 2].plot(d["checkpoints"], d["precision"], **style)
        for c, (xl, yl) in enumerate(
            (
                ("feasible samples", f"cov1 (ε = {eps_label})"),
                ("CPU-seconds of the sampler (sampling + filtering)", f"cov1 (ε = {eps_label})"),
                ("feasible samples", "precision (simulated)"),
            )
        ):
            ax = axes[r, c]
            ax.set_xscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            ax.set_title(o["name"], fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--objects", default=DEFAULT_OBJECTS, help=f"comma-separated ycb:NAME / builtin:box / NAME (= ycb:NAME) (default {DEFAULT_OBJECTS})"
    )
    ap.add_argument("--step", type=float, default=0.02, help="reference lattice step [m] (default 0.02)")
    ap.add_argument("--level", type=int, default=2, help="reference SO(3) grid level L (default 2)")
    ap.add_argument("--n", type=int, default=2000, help="feasible samples per sampler (default 2000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--eps", type=float, nargs="+", default=[10.0, 20.0, 30.0], help="cov1 radii [mm-deg]")
    ap.add_argument("--robust-eps", type=float, default=10.0, help="ε of robust_{ε,γ}(R) [mm-deg] (default 10)")
    ap.add_argument("--gamma", type=float, default=0.5, help="γ of robust_{ε,γ}(R) (default 0.5)")
    ap.add_argument("--omega", default="paper", help="ρ's weight: paper (default), graspgrid-v1, or rad/m")
    ap.add_argument("--no-sobol", action="store_true", help="skip the Sobol variants")
    ap.add_argument("--jobs", type=int, default=2, help="parallel evaluation processes (default 2)")
    ap.add_argument("--workers", type=int, default=2, help="Ray workers of the reference jobs (default 2)")
    ap.add_argument("--out", type=Path, default=Path("results/compare_samplers"), help="work directory")
    ap.add_argument("--docs", type=Path, default=Path("docs/sampler_comparison"), help="table/plot directory")
    args = ap.parse_args()
    if args.n < 1:
        ap.error("--n must be >= 1")

    t_start = time.perf_counter()
    refs = parse_objects(args.objects)
    check_objects(refs)

    from graspgrid.evaluation import plot_curves
    from graspgrid.metrics import mm_deg, omega_value
    from graspgrid.reference import load_reference
    from graspgrid.samplers import CONFIGURATIONS

    configs = {label: (s, dict(p)) for label, (s, p) in CONFIGURATIONS.items()}
    if not args.no_sobol:
        for label in SOBOL_VARIANTS:
            s, p = CONFIGURATIONS[label]
            configs[f"{label}+sobol"] = (s, {**p, "qmc": "sobol"})
    omega = omega_value(args.omega)
    eps = [mm_deg(e, omega) for e in args.eps]
    robust_eps = mm_deg(args.robust_eps, omega)

    # 1-2. references (sequential: each job already uses --workers CPUs)
    objects = []
    for given in refs:
        ref = given
        s = ensure_reference(ref, args.out, args.step, args.level, args.workers, object_name(given))
        t0 = time.perf_counter()
        R = load_reference(s["results"])
        if R.labels != "simulated":
            die(f"compare_samplers: reference of {ref} is not simulated")
        print(
            f"[reference] {ref}: |R| = {len(R):,} held grasps of {R.feasible:,} feasible (loaded in {time.perf_counter() - t0:.1f} s)",
            flush=True,
        )
        objects.append(
            {
                "ref": ref,
                "name": object_name(given),
                "dataset": s["results"],
                "job_id": s["job_id"],
                "poses": s["poses"],
                "feasible": s["counts"]["feasible"],
                "collision": s["counts"]["collision"],
                "empty": s["counts"]["empty"],
                "simulated": s["simulated"],
                "sim_succeeded": s["sim_succeeded"],
                "reference_size": len(R),
                "seconds": s["seconds"],
                "workers": s["workers"],
                "grid": s["grid"],
                "reused": s["reused"],
            }
        )
        del R

    # 3. evaluations, cached per (object, configuration)
    setting = {
        "n": args.n,
        "seed": args.seed,
        "eps": eps,
        "robust_eps": robust_eps,
        "gamma": args.gamma,
        "omega": omega,
        "cache_version": 5,
    }
    evals: dict[str, dict] = {o["name"]: {} for o in objects}
    todo = []
    for o in objects:
        edir = args.out / o["name"] / "eval"
        edir.mkdir(parents=True, exist_ok=True)
        for label, (sampler, params) in configs.items():
            cache = edir / (label.replace("/", "_").replace(",", "_").replace("+", "_") + ".json")
            task = {
                "ref": o["ref"],
                "name": o["name"],
                "dataset": o["dataset"],
                "label": label,
                "sampler": sampler,
                "params": params,
                **setting,
                "cache": str(cache),
            }
            if cache.is_file():
                cached = json.loads(cache.read_text())
                if cached.get("setting") == {**setting, "dataset": o["dataset"]}:
                    evals[o["name"]][label] = cached["evaluation"]
                    continue
            todo.append(task)
    print(f"[evaluate] {len(todo)} evaluations to run ({sum(len(v) for v in evals.values())} cached), {args.jobs} processes", flush=True)
    t_eval = time.perf_counter()
    # tasks sorted by object so a worker process reuses its loaded reference
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = {pool.submit(evaluate_one, t): t for t in todo}
        for fut in as_completed(futures):
            t = futures[fut]
            d = fut.result()
            Path(t["cache"]).write_text(json.dumps({"setting": {**setting, "dataset": t["dataset"]}, "evaluation": d}) + "\n")
            evals[t["name"]][t["label"]] = d
            k = _eps_key(eps[len(eps) // 2])
            print(
                f"[evaluate] {t['name']:16s} {t['label']:24s} {d['feasible_per_cpu_s']:9.1f} feasible/CPU-s  "
                f"cov1@{args.eps[len(eps) // 2]:g} {100 * d['coverage'][k][-1]:5.1f} %  "
                f"precision {100 * d['precision'][-1]:5.1f} %  ({d['wall_s']:.0f} s)",
                flush=True,
            )
    eval_wall = time.perf_counter() - t_eval
    evals = {o: {label: evals[o][label] for label in configs} for o in evals}  # configuration order

    # 4. outputs
    args.docs.mkdir(parents=True, exist_ok=True)
    mid = len(eps) // 2
    key = _eps_key(eps[mid])
    for o in objects:
        plot_curves(
            [_as_eval(d) for d in evals[o["name"]].values()],
            args.docs / f"{o['name']}.png",
            title=f"{o['name']}: reference {args.step * 100:g} cm / L = {args.level}, |R| = "
            f"{o['reference_size']:,}; ε = {args.eps[mid]:g} mm-deg",
            eps_key=key,
        )
    plot_all(args.docs / "all_objects.png", objects, evals, key, f"{args.eps[mid]:g} mm-deg")
    table = write_table(args.docs / "table.md", objects, evals, args.eps, args.robust_eps, args.gamma, omega)
    wall = time.perf_counter() - t_start
    out = {
        "bench": "compare_samplers",
        "command": " ".join([Path(sys.argv[0]).as_posix()] + sys.argv[1:]),
        "settings": {
            "objects": refs,
            "step": args.step,
            "level": args.level,
            "n": args.n,
            "seed": args.seed,
            "eps_mm_deg": args.eps,
            "eps_rad": eps,
            "robust_eps_mm_deg": args.robust_eps,
            "robust_eps_rad": robust_eps,
            "gamma": args.gamma,
            "omega": omega,
            "jobs": args.jobs,
            "configurations": {k: {"sampler": s, "params": p} for k, (s, p) in configs.items()},
        },
        "machine": {"cpus": os.cpu_count(), "loadavg_at_end": [round(x, 2) for x in os.getloadavg()]},
        "wall_s": {"total": round(wall, 1), "evaluations": round(eval_wall, 1), "references": {o["name"]: o["seconds"] for o in objects}},
        "references": objects,
        "evaluations": evals,
    }
    text = json.dumps(out, indent=1)
    if len(text) > RESULTS_JSON_LIMIT:  # keep the committed file small: trim the missed-grasp lists
        for per in evals.values():
            for d in per.values():
                d["missed"] = d["missed"][:5]
        text = json.dumps(out, indent=1)
    (args.docs / "results.json").write_text(text + "\n")
    print(table)
    print(
        json.dumps(
            {
                "bench": "compare_samplers",
                "docs": str(args.docs),
                "work": str(args.out),
                "objects": [o["name"] for o in objects],
                "evaluations": sum(len(v) for v in evals.values()),
                "wall_s": round(wall, 1),
                "reference_wall_s": {o["name"]: o["seconds"] for o in objects},
                "evaluation_wall_s": round(eval_wall, 1),
            }
        )
    )


if __name__ == "__main__":
    main()
