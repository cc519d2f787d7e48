"""The sampler comparison at the paper's scale: every sampler on several YCB objects against a dense reference.

Steps (each cached under ``--out``; a rerun continues where a killed one stopped):

1. **Reference** per object (:mod:`experiment.reference`): the dense grid at ``--step`` / ``--level``
   (``--fine-objects`` at ``--fine-step``) filtered and its feasible poses simulated in MuJoCo with
   the default SimulationSpec by the workers' own chunk code (graspgrid.pipeline.ChunkProcessor) in
   ``--jobs`` processes; resumable per chunk. R = the feasible grid grasps held after shaking;
   robust_{ε,γ}(R) per ω (``--robust-eps`` mm-deg, ``--gamma``) is computed once and cached.
2. **Parts** (:mod:`experiment.stream`): each sampler configuration × object, ``--n-large`` feasible
   samples for approach / antipodal, ``--n-small`` for uniform / Zhou, drawn in batches of
   ``--batch`` (batch k from random stream (seed, k)); coverage is updated incrementally and exactly
   (a covered array per ε and an exact nearest-sample distance per reference grasp, per ω) at
   checkpoints (30 log-spaced counts, every 10k up to 100k, and the two budgets); the first ``--sim-n`` samples are
   simulated for precision. Each part is checkpointed after every batch. Parts run in ``--jobs``
   processes, longest first.
3. **Outputs** under ``--docs``: ``results.json`` (settings, references, every part's checkpoints and
   batches with wall and CPU seconds), figures (:mod:`experiment.figures`: cov1 at every ε, cov3 and
   robust cov1, mean ± std over objects, vs samples and vs the sampler's CPU-seconds, log x, and a
   linear 0–100k zoom; ω = paper in the figures, both readings in results.json and claims.md) and
   ``claims.md`` (:mod:`experiment.claims`: each of the paper's statements with a verdict computed
   from the results, at the headline ε and at every ε) and ``table.md`` (:mod:`experiment.tables`:
   the references and every part's final values).

``--plan`` (:mod:`experiment.plan`) measures the rates on small pieces (a few grid chunks filtered,
a few dozen grasps simulated, 1,500 samples per sampler, one NN update on a proxy R) and prints the
predicted wall time of the run with the given settings; it writes nothing but ``--out/plan.json``.

Defaults, and why (2 cores, about 2.5 h of background time; numbers from ``--plan`` on this machine,
single-thread CPU while other work loaded it). The references and the 1 M-sample parts dominate.
A 2 cm / L = 2 grid is ~2.1 M poses (~0.14 M feasible to simulate, 3–9 min on 2 processes); 1 cm /
L = 2 is 8× that (16.6–17.3 M poses, 21–69 min). The sugar box has the cheapest 1 cm reference and
the smallest R (so the cheapest coverage updates), so ``--fine-objects 004_sugar_box`` is at 1 cm /
L = 2 and the mug and banana at 2 cm / L = 2; the mug at 1 cm instead was predicted at 2.83 h, a
second 1 cm object does not fit. Budgets are the minimums asked for: 1 M feasible samples for the
five approach / antipodal configurations, 300 k for uniform and Zhou (200–400 candidates per
feasible sample: ~600–1,000 feasible per CPU-s), 5,000 simulated per part; no Sobol variants
(``--sobol`` adds them). approach(0,π) is the slowest part (~400–600 feasible per CPU-s, ~30 min per
object for 1 M). ε = 10, 20, 30, 50 mm-deg; the headline ε (the claims' verdicts) is 20 mm-deg: one
lattice step of the 2 cm references and one L = 2 rotation step (neighbours 14.7° apart) under the
paper's ω. The first full run showed why not 30 (the plan's choice, a 2 cm / L = 2 cell's covering
radius): at 1 M samples every configuration but approach(0,0) covers ≥ 97 % of R at 30 and 50, so the
ranks there are noise; at 10 every curve is still limited by sample density. claims.md judges every
ε anyway. Robust set: ε =
20 mm-deg, γ = 0.5 (at 10 mm-deg under the paper's ω a 2 cm grid grasp's ball holds only itself, so
robust_10 would be all of R).
``--plan`` for these defaults (72 CPU-s, 3.2 min wall): references 30.9 min + robust sets 0.3 min +
parts 118.7 min (3.90 CPU-h on 2 processes) + outputs 1 min = 2.52 h, at the budget; the three
approach(0,π) parts are 1.6 CPU-h of it (``--n-large`` is the lever if the rates measured then
were loaded by other work).

Objects: ``ycb:NAME``, ``builtin:box``, or a bare ``NAME`` meaning ``ycb:NAME``; a missing YCB mesh
exits with status 2 and says to run ``graspgrid fetch-ycb``. Tiny end-to-end run (about a minute)::

    python bench/compare_samplers.py --objects builtin:box --step 0.03 --level 1 --n-large 3000 \
        --n-small 2000 --batch 1000 --sim-n 100 --out /tmp/cs --docs /tmp/cs/docs

Last line of stdout: one JSON object (where the outputs are, wall time).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiment.settings import OMEGAS, configurations, safe_name, settings_hash

DEFAULT_OBJECTS = "025_mug,004_sugar_box,011_banana"
CACHE_VERSION = 1


def die(message: str, code: int = 2) -> None:
    print(message, file=sys.stderr, flush=True)
    sys.exit(code)


def parse_objects(text: str) -> list[str]:
    refs = []
    for tok in (t.strip() for t in text.split(",")):
        if tok:
            explicit = tok.startswith(("ycb:", "builtin:")) or "/" in tok or tok.endswith((".obj", ".stl", ".ply", ".glb", ".off"))
            refs.append(tok if explicit else f"ycb:{tok}")
    if not refs:
        die("compare_samplers: --objects is empty")
    return refs


def object_name(ref: str) -> str:
    if ref.startswith("builtin:"):
        return ref.replace(":", "_")
    return ref.split(":", 1)[1] if ref.startswith("ycb:") else Path(ref).stem


def check_objects(refs: list[str]) -> None:
    """Exit 2 with a clear message when a YCB mesh or a mesh file is missing."""
    from graspgrid.errors import UnreadableMeshError
    from graspgrid.objects.catalog import SHARED_YCB, ycb_dirs, ycb_mesh_path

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


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    a = ap.add_argument
    a("--objects", default=DEFAULT_OBJECTS, help=f"comma-separated ycb:NAME / builtin:box / NAME (default {DEFAULT_OBJECTS})")
    a("--step", type=float, default=0.02, help="reference lattice step [m] (default 0.02)")
    a(
        "--fine-objects",
        default="004_sugar_box",
        help="objects (names) whose reference uses --fine-step (default 004_sugar_box; '' for none)",
    )
    a("--fine-step", type=float, default=0.01, help="lattice step [m] of the --fine-objects (default 0.01)")
    a("--level", type=int, default=2, help="reference SO(3) grid level L (default 2)")
    a("--n-large", type=int, default=1_000_000, help="feasible samples per approach / antipodal part (default 1,000,000)")
    a("--n-small", type=int, default=300_000, help="feasible samples per uniform / Zhou part (default 300,000)")
    a("--batch", type=int, default=50_000, help="feasible samples per batch (default 50,000)")
    a("--sim-n", type=int, default=5000, help="first samples of each part simulated for precision (default 5,000)")
    a("--seed", type=int, default=0)
    a("--eps", type=float, nargs="+", default=[10.0, 20.0, 30.0, 50.0], help="cov1 radii [mm-deg] (default 10 20 30 50)")
    a("--headline-eps", type=float, default=20.0, help="the ε [mm-deg] of the claims' headline verdicts (default 20)")
    a("--robust-eps", type=float, default=20.0, help="ε of robust_{ε,γ}(R) [mm-deg] (default 20)")
    a("--gamma", type=float, default=0.5, help="γ of robust_{ε,γ}(R) (default 0.5)")
    a("--sobol", action="store_true", help="add the Sobol variants of uniform and antipodal(pi/6,0)")
    a("--jobs", type=int, default=2, help="processes (reference chunks, parts) (default 2)")
    a("--out", type=Path, default=Path("results/compare_samplers"), help="work directory (caches)")
    a("--docs", type=Path, default=Path("docs/sampler_comparison"), help="results.json, figures, claims.md")
    a("--plan", action="store_true", help="measure rates on small pieces and predict the run's wall time; run nothing")
    a("--budget-hours", type=float, default=2.5, help="the wall-time budget --plan compares against (default 2.5)")
    a("--stop-after-parts", type=int, default=0, help=argparse.SUPPRESS)  # test hook: exit like a kill
    a("--stop-after-batches", type=int, default=0, help=argparse.SUPPRESS)  # test hook (with --jobs 1)
    args = ap.parse_args(argv)
    if min(args.n_large, args.n_small, args.batch) < 1 or args.sim_n < 0:
        ap.error("--n-large, --n-small, --batch must be >= 1 and --sim-n >= 0")
    if args.headline_eps not in args.eps:
        ap.error("--headline-eps must be one of --eps")
    return args


def object_plan(args) -> list[dict]:
    """[{ref, name, step, level}] in --objects order."""
    fine = {object_name(r) for r in parse_objects(args.fine_objects)} if args.fine_objects.strip() else set()
    return [
        {"ref": r, "name": object_name(r), "step": args.fine_step if object_name(r) in fine else args.step, "level": args.level}
        for r in parse_objects(args.objects)
    ]


def part_tasks(args, objects: list[dict], omegas: dict, eps: dict) -> list[dict]:
    """One task per (object, configuration), the longest first (large budgets, slow samplers)."""
    tasks = []
    for o in objects:
        for label, (sampler, params, budget) in configurations(args.sobol).items():
            n = args.n_large if budget == "large" else args.n_small
            key_d = {
                "v": CACHE_VERSION,
                "grid": o["summary"]["grid_hash"],
                "object": o["summary"]["object_id"],
                "sim": o["summary"]["sim_spec_hash"],
                "prepared": o["prepared_meta"]["key"],
                "label": label,
                "params": params,
                "n": n,
                "batch": args.batch,
                "sim_n": args.sim_n,
                "seed": args.seed,
                "eps": eps,
                "extra": [args.n_small, args.n_large],
            }
            tasks.append(
                {
                    "ref": o["ref"],
                    "name": o["name"],
                    "label": label,
                    "file": safe_name(label),
                    "sampler": sampler,
                    "params": params,
                    "n": n,
                    "batch": args.batch,
                    "sim_n": args.sim_n,
                    "seed": args.seed,
                    "eps": eps,
                    "omegas": omegas,
                    "prepared": str(o["prepared"]),
                    "state_dir": str(args.out / o["name"] / "parts"),
                    "key": settings_hash(key_d),
                    "extra_checkpoints": [args.n_small, args.n_large],
                    "stop_after_batches": args.stop_after_batches,
                }
            )
    slow = ("uniform", "zhou", "approach(0,pi)")
    return sorted(tasks, key=lambda t: (-t["n"], not t["label"].startswith(slow)))


def run_parts(args, tasks: list[dict]) -> dict:
    """{(object, label): part result}; parts in --jobs processes (in this process for --jobs 1)."""
    from experiment.stream import run_part

    results, finished = {}, 0

    def record(t, meta):
        nonlocal finished
        results[(t["name"], t["label"])] = meta
        last = meta["rows"][-1]
        h = f"{args.headline_eps:g}"
        c1 = last["cov1"]["paper"] or {}
        cov = c1[min(c1, key=lambda k: abs(float(k) - eps_rad_paper[h]))] if c1 else float("nan")
        print(f"[part] {t['name']:16s} {t['label']:24s} n={last['n']:,} cov1@{h} {100 * cov:5.1f} %", flush=True)
        finished += 1
        if args.stop_after_parts and finished >= args.stop_after_parts and len(results) < len(tasks):
            os._exit(75)  # test hook: stop like a killed run

    from graspgrid.scoring.metrics import mm_deg, omega_value

    eps_rad_paper = {f"{e:g}": mm_deg(e, omega_value("paper")) for e in args.eps}
    if args.jobs <= 1:
        for t in tasks:
            record(t, run_part(t))
        return results
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(run_part, t): t for t in tasks}
        for fut in as_completed(futures):
            record(futures[fut], fut.result())
    return results


def main(argv=None) -> None:
    args = parse_args(argv)
    t_start, c_start = time.perf_counter(), time.process_time()
    objects = object_plan(args)
    check_objects([o["ref"] for o in objects])
    from graspgrid.scoring.metrics import mm_deg, omega_value

    omegas = {w: omega_value(w) for w in OMEGAS}
    eps = {w: [mm_deg(e, om) for e in args.eps] for w, om in omegas.items()}
    if args.plan:
        from experiment.plan import run_plan

        run_plan(args, objects, omegas, eps)
        return

    from experiment.claims import judge_claims, write_claims
    from experiment.figures import plot_all
    from experiment.reference import ensure_reference, prepare_reference
    from experiment.tables import write_tables

    timings = {"references": {}, "prepare": {}}
    for o in objects:
        t0 = time.perf_counter()
        o["summary"] = ensure_reference(o["ref"], args.out, o["name"], o["step"], o["level"], args.jobs)
        timings["references"][o["name"]] = round(time.perf_counter() - t0, 1)
        o["prepared"], o["prepared_meta"] = prepare_reference(o["summary"], omegas, args.robust_eps, args.gamma)
    tasks = part_tasks(args, objects, omegas, eps)
    print(f"[parts] {len(tasks)} parts in {args.jobs} processes", flush=True)
    t0 = time.perf_counter()
    results = run_parts(args, tasks)
    timings["parts_wall_s"] = round(time.perf_counter() - t0, 1)

    parts = []
    for t in tasks:
        m = results[(t["name"], t["label"])]
        b = m["batches"]
        parts.append(
            {
                "object": t["name"],
                "label": t["label"],
                "sampler": t["sampler"],
                "params": t["params"],
                "n": t["n"],
                "attempts": b[-1]["attempts"],
                "sampling_cpu_s": round(b[-1]["sampling_cpu_s"], 3),
                "nn_cpu_s": round(sum(x["batch_nn_cpu_s"] for x in b), 3),
                "sim_cpu_s": round(sum(x["batch_sim_cpu_s"] for x in b), 3),
                "wall_s": round(sum(x["batch_wall_s"] for x in b), 2),
                "feasible_per_cpu_s": t["n"] / max(1e-9, b[-1]["sampling_cpu_s"]),
                "precision": m["rows"][-1].get("precision", next((r["precision"] for r in reversed(m["rows"]) if "precision" in r), None)),
                "simulated": len(m.get("sim_success", [])),
                "checkpoints": m["rows"],
                "batches": b,
            }
        )
    references = [
        {
            **{k: o[k] for k in ("ref", "name", "step", "level")},
            **o["summary"],
            **{k: o["prepared_meta"][k] for k in ("reference_size", "robust_size")},
            "prepare_wall_s": o["prepared_meta"]["wall_s"],
        }
        for o in objects
    ]
    settings = {
        k: getattr(args, k)
        for k in ("n_large", "n_small", "batch", "sim_n", "seed", "eps", "headline_eps", "robust_eps", "gamma", "sobol", "jobs")
    }
    settings.update(omegas=omegas, eps_rad=eps, objects=[{k: o[k] for k in ("ref", "name", "step", "level")} for o in objects])
    out = {"bench": "compare_samplers", "command": " ".join(["bench/compare_samplers.py"] + sys.argv[1:]), "settings": settings}
    out["references"], out["parts"] = references, parts
    claims = judge_claims(out)
    out["claims"] = claims
    args.docs.mkdir(parents=True, exist_ok=True)
    figures = plot_all(out, args.docs)
    write_claims(out, claims, args.docs / "claims.md")
    timings.update(total_wall_s=round(time.perf_counter() - t_start, 1), main_process_cpu_s=round(time.process_time() - c_start, 1))
    out["timings"] = timings
    out["machine"] = {"cpus": os.cpu_count(), "loadavg_at_end": [round(x, 2) for x in os.getloadavg()]}
    (args.docs / "results.json").write_text(json.dumps(out, indent=1) + "\n")
    write_tables(out, args.docs / "table.md")
    for c in claims:
        print(f"[claim] {c['verdict']:>7s}: {c['claim']}", flush=True)
    print(json.dumps({"bench": "compare_samplers", "docs": str(args.docs), "work": str(args.out), "figures": figures, **timings}))


if __name__ == "__main__":
    main()
