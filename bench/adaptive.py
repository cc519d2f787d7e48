"""Verified coverage per simulation: the adaptive sampler against the paper's seven configurations.

For every object (design objects and held-out ones) and sampler, the measure is *verified coverage*:
cov1 of R (the dense reference's held grasps) by the sampler's grasps that **held in simulation**,
at ε = 20 mm-deg under ω = paper and at the reference-derived ε (ω·step + half the SO(3) level's
nominal angle / 2: 35 mm-deg at 2 cm / L = 2), against the number of simulations and against
CPU-seconds. Printed per object: simulations and CPU-seconds to reach 50 % and 80 % of R, the
ratio best-paper / adaptive, precision (held share), cov3 of R and the mean pairwise ρ of the held
grasps in the first ``--prefix`` simulations (diversity). Last line: one JSON object
``{"bench": "adaptive", "objects": {NAME: {"target", "sims_to_target": {"adaptive", "best_paper",
"best_paper_sampler"}, "ratio"}}, "min_ratio"}``.

Steps (each cached under ``--out``; a rerun continues where a killed one stopped, per part):

1. **References**: bench/experiment/reference.py (the sampler comparison's code and cache
   layout, ``--ref-work``): the grid at ``--step`` / ``--level`` filtered and every feasible pose
   simulated; R = held grid grasps.
2. **Paper parts**: configuration c draws feasible samples in batches of ``--paper-batch`` (batch k
   from stream (seed, k)), in draw order; simulation i is the i-th feasible sample (every drawn
   feasible sample is counted as simulated). The first ``--prefix`` are simulated (precision, the
   CPU-seconds per simulation, cov3 and spread). After that only the samples that *can* change the
   verified coverage are simulated: those within the largest ε of a reference grasp not yet covered
   at the smallest ε when their batch starts. A sample farther than that covers nothing new
   whatever its label, so the curves are exactly those of simulating everything; the CPU axis
   charges every counted simulation at the prefix's measured CPU-seconds per simulation.
3. **Adaptive parts**: :func:`graspgrid.samplers.adaptive.run_adaptive`, batches of ``--batch``,
   every proposal simulated in this process; the CPU axis is its measured process CPU (sampling,
   filtering, simulation, the sampler's kNN model). Scoring (the judge) is not charged.
4. Parts stop at verified cov1 ≥ 80 % of R at ε = 20 mm-deg or at their cap (``--paper-cap``,
   ``--adaptive-cap`` simulations); a target not reached within the cap is reported as not reached.
   Crossings are exact (the index of the simulation that covered the k-th reference grasp).

Outputs under ``--docs``: ``results.json``, ``table.md``, ``coverage.png`` (verified cov1 at 20
mm-deg vs simulations and vs CPU-seconds, one row per object), ``coverage_eps35.png``.

``--quick``: the sampler comparison's three objects as design objects and 037_scissors,
035_power_drill held out, all at 2 cm / L = 2 on 16 random grid chunks each (``--ref-chunks``:
R restricted to ~25 % of the orientations, see :func:`subset_reference`), caps 12,000 simulations
per part. Measured cost (docs/adaptive_sampler.md): ~100 CPU-s per paper part and ~170 per
adaptive part, so ~20 CPU-min per object with its references cached, plus 220-610 CPU-s per
16-chunk reference.

Tiny run (a few minutes): ``python bench/adaptive.py --objects builtin:box --heldout '' --step 0.03
--level 1 --paper-cap 3000 --adaptive-cap 2000 --batch 200 --prefix 500 --configs 'antipodal(pi/6,0);uniform'
--out /tmp/ad --docs /tmp/ad/docs``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiment.settings import read_json, safe_name, settings_hash, write_json_atomic

DESIGN = "025_mug,011_banana,004_sugar_box"
HELDOUT = "037_scissors,035_power_drill"
TARGETS = (0.5, 0.8)
EPS_MM = 20.0
# The variants compared (graspgrid.samplers.adaptive.AdaptiveSampler parameters); "adaptive" is the headline.
VARIANTS = {
    "adaptive": {},
    "adaptive-explore-only": {"explore": 1.0},
    "adaptive-no-repulsion": {"repulsion": 0.0, "screen": 0.0},
}
CACHE_VERSION = 1


def die(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
    sys.exit(2)


def refs(text: str) -> list[str]:
    out = []
    for tok in (t.strip() for t in text.split(",")):
        if tok:
            out.append(tok if tok.startswith(("ycb:", "builtin:")) else f"ycb:{tok}")
    return out


def name_of(ref: str) -> str:
    return ref.replace(":", "_") if ref.startswith("builtin:") else ref.split(":", 1)[1]


# --------------------------------------------------------------------------- verified coverage


class Verified:
    """First covering simulation of every reference grasp, per ε: ``first[e, g]`` = index of the first
    held simulated pose within ε_e of R[g] (int64 max if none). cov1 after n simulations =
    mean(first[e] < n). Exact (graspgrid.scoring.metrics.PoseIndex)."""

    NONE = np.iinfo(np.int64).max

    def __init__(self, Rt, Rq, eps: list[float], omega: float):
        self.Rt, self.Rq, self.eps, self.omega = Rt, Rq, np.asarray(eps, float), omega
        self.first = np.full((len(eps), len(Rt)), self.NONE, np.int64)

    def _open(self) -> np.ndarray:
        return np.flatnonzero(self.first[int(np.argmin(self.eps))] == self.NONE)

    def relevant(self, t, q) -> np.ndarray:
        """(n,) bool: within the largest ε of a reference grasp not covered at the smallest ε."""
        from graspgrid.scoring.metrics import PoseIndex

        rows = self._open()
        if not len(rows) or not len(t):
            return np.zeros(len(t), bool)
        d, _ = PoseIndex(self.Rt[rows], self.Rq[rows], omega=self.omega, workers=1).nearest(t, q, max_distance=float(self.eps.max()))
        return np.isfinite(d)

    def fold(self, t, q, index) -> None:
        """Held poses t (n,3), q (n,4) with their simulation indices (n,) (in any order)."""
        from graspgrid.scoring.metrics import PoseIndex, rho, within

        rows = self._open()
        if not len(rows) or not len(t):
            return
        idx = PoseIndex(self.Rt[rows], self.Rq[rows], omega=self.omega, workers=1)
        i, j = idx.pairs_within(t, q, float(self.eps.max()))
        if not len(i):
            return
        d = rho(t[i], q[i], self.Rt[rows[j]], self.Rq[rows[j]], omega=self.omega)
        for e, eps in enumerate(self.eps):
            m = within(d, eps)
            np.minimum.at(self.first[e], rows[j[m]], np.asarray(index)[i[m]])

    def cov(self, n: int) -> list[float]:
        return [float(np.mean(f < n)) if f.size else 0.0 for f in self.first]

    def sims_to(self, frac: float) -> list[int | None]:
        """Per ε: simulations needed until cov1 ≥ frac (None if not reached)."""
        out = []
        for f in self.first:
            k = max(1, math.ceil(frac * len(f) - 1e-9))
            v = np.partition(f, k - 1)[k - 1] if len(f) else self.NONE
            out.append(None if v == self.NONE else int(v) + 1)
        return out


def diversity(Rt, Rq, t, q, omega: float) -> dict:
    """cov3 of R by poses (t, q) and their mean pairwise ρ [mm-deg] (≤ 2,000 of them, evenly spaced)."""
    from graspgrid.scoring.metrics import PoseIndex, rho_matrix, to_mm_deg

    if not len(t):
        return {"cov3": 0.0, "mean_pairwise_rho_mm_deg": None, "n": 0}
    d, _ = PoseIndex(t, q, omega=omega, workers=1).nearest(Rt, Rq)
    pick = np.linspace(0, len(t) - 1, min(len(t), 2000)).astype(int)
    m = rho_matrix(t[pick], q[pick], t[pick], q[pick], omega=omega)
    iu = np.triu_indices(len(pick), 1)
    spread = float(to_mm_deg(m[iu].mean(), omega)) if len(iu[0]) else None
    return {"cov3": float(np.exp(-d.mean())), "mean_pairwise_rho_mm_deg": spread, "n": int(len(t))}


# --------------------------------------------------------------------------- parts


def _setup(task):
    from graspgrid.filtering import make_filter
    from graspgrid.grippers.builtins import franka_panda
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.scoring.metrics import omega_value

    obj = resolve_object(task["ref"])
    g = franka_panda()
    prep = np.load(task["prepared"])
    omega = omega_value("paper")
    V = Verified(prep["positions"], prep["quats"], task["eps"], omega)
    return obj, g, make_filter(obj, g, poses="scattered"), V, omega


def _finish(task, V, rows, labels_prefix, extra) -> dict:
    sims_to = {
        f"{e:g}": {f"{fr:g}": n for fr, n in zip(TARGETS, [V.sims_to(fr)[i] for fr in TARGETS])} for i, e in enumerate(task["eps_mm"])
    }
    ns = np.array([r["sims"] for r in rows], float)
    cpu = np.array([r["cpu_s"] for r in rows], float)

    def cpu_at(n):
        return None if n is None else float(np.interp(n, np.r_[0.0, ns], np.r_[0.0, cpu]))

    cpu_to = {e: {fr: cpu_at(n) for fr, n in d.items()} for e, d in sims_to.items()}
    out = {
        "key": task["key"],
        "object": task["name"],
        "label": task["label"],
        "kind": task["kind"],
        "reference_size": int(V.first.shape[1]),
        "sims": int(ns[-1]) if len(ns) else 0,
        "sims_to": sims_to,
        "cpu_to": cpu_to,
        "precision_prefix": float(np.mean(labels_prefix)) if len(labels_prefix) else None,
        "rows": rows,
        **extra,
    }
    write_json_atomic(Path(task["file"]), out)
    return out


def run_paper(task: dict) -> dict:
    """One paper configuration on one object (module docstring, step 2)."""
    from graspgrid.geometry.transforms import poses_to_matrices
    from graspgrid.samplers import draw_feasible, make_sampler
    from graspgrid.simulation.rollout import GraspSimulator

    cached = read_json(Path(task["file"]))
    if cached is not None and cached.get("key") == task["key"]:
        return cached
    obj, g, filt, V, omega = _setup(task)
    sim = GraspSimulator(obj, None)
    B, cap, prefix = task["batch"], task["cap"], task["prefix"]
    n, samp_cpu, sim_cpu_prefix, simulated = 0, 0.0, 0.0, 0
    labels, rows, pre_t, pre_q = [], [], [], []
    rate = None  # CPU-s per simulation, from the prefix
    k = 0
    while n < cap:
        s = make_sampler(task["sampler"], obj, g, seed=np.random.SeedSequence([task["seed"], k]), params=task["params"])
        m = min(B, cap - n)
        r = draw_feasible(s, filt, m)
        samp_cpu += r.cpu_seconds
        t, q = r.positions, r.quats
        index = n + np.arange(m)
        in_pre = index < prefix
        todo = in_pre | (V.relevant(t, q) & ~in_pre)
        c0 = time.process_time()
        ok = np.zeros(m, bool)
        if todo.any():
            ok[todo] = np.asarray(sim.simulate(poses_to_matrices(t[todo], q[todo])).object_in_gripper, bool)
        c1 = time.process_time()
        simulated += int(todo.sum())
        if in_pre.any():
            # the prefix's CPU per simulation (all of it simulated, in draw order): the rate every counted simulation is charged
            share = in_pre[todo].sum() / max(1, todo.sum())
            sim_cpu_prefix += (c1 - c0) * share
            labels += ok[in_pre].astype(int).tolist()
            pre_t.append(t[in_pre & ok]), pre_q.append(q[in_pre & ok])
            rate = sim_cpu_prefix / len(labels)
        V.fold(t[ok], q[ok], index[ok])
        n += m
        rows.append(
            {
                "sims": n,
                "sampling_cpu_s": round(samp_cpu, 3),
                "cpu_s": round(samp_cpu + n * (rate or 0.0), 3),
                "cov1": V.cov(n),
                "simulated": simulated,
            }
        )
        k += 1
        if min(V.cov(n)) >= max(TARGETS):
            break
    sim.close()
    Pt = np.concatenate(pre_t) if pre_t else np.zeros((0, 3))
    Pq = np.concatenate(pre_q) if pre_q else np.zeros((0, 4))
    extra = {
        "sim_cpu_s_per_sim": rate,
        "actually_simulated": simulated,
        "diversity_prefix": diversity(V.Rt, V.Rq, Pt, Pq, omega),
        "precision": float(np.mean(labels)) if labels else None,
    }
    return _finish(task, V, rows, labels, extra)


def run_adaptive_part(task: dict) -> dict:
    """One adaptive variant on one object (module docstring, step 3)."""
    from graspgrid.geometry.transforms import poses_to_matrices
    from graspgrid.samplers.adaptive import AdaptiveSampler, run_adaptive
    from graspgrid.simulation.rollout import GraspSimulator

    cached = read_json(Path(task["file"]))
    if cached is not None and cached.get("key") == task["key"]:
        return cached
    obj, g, filt, V, omega = _setup(task)
    c_build = time.process_time()
    sim = GraspSimulator(obj, None)
    sampler = AdaptiveSampler(obj, g, np.random.default_rng(task["seed"]), **task["params"])
    build_cpu = time.process_time() - c_build  # the sampler's set-up is charged too (the explorers' surface tables)
    rows: list[dict] = []
    cpu = [build_cpu]

    def simulate(t, q):
        return sim.simulate(poses_to_matrices(t, q)).object_in_gripper

    def progress(run):
        b = run.batches[-1]
        cpu[0] += b["propose_cpu_s"] + b["sim_cpu_s"] + b["observe_cpu_s"]
        a = b["sims"] - b["batch_sims"]
        ok = run.success[a:]
        V.fold(run.positions[a:][ok], run.quats[a:][ok], a + np.flatnonzero(ok))
        rows.append({"sims": b["sims"], "cpu_s": round(cpu[0], 3), "cov1": V.cov(b["sims"]), "held": b["held"], "step": b["step"]})
        return min(V.cov(b["sims"])) >= max(TARGETS)

    run = run_adaptive(sampler, filt, simulate, sims=task["cap"], batch=task["batch"], progress=progress)
    sim.close()
    P = task["prefix"]
    okp = run.success[:P]
    extra = {
        "precision": float(run.success.mean()) if len(run.success) else None,
        "precision_local": float(run.success[run.local].mean()) if run.local.any() else None,
        "local_share": float(run.local.mean()) if len(run.local) else None,
        "held": run.held,
        "stop": run.stop,
        "sampler_cpu_s": {
            "setup": round(build_cpu, 3),
            "propose": round(sum(b["propose_cpu_s"] for b in run.batches), 3),
            "simulate": round(sum(b["sim_cpu_s"] for b in run.batches), 3),
            "observe": round(sum(b["observe_cpu_s"] for b in run.batches), 3),
        },
        "diversity_prefix": diversity(V.Rt, V.Rq, run.positions[:P][okp], run.quats[:P][okp], omega),
        "diversity_final": diversity(V.Rt, V.Rq, run.positions[run.success], run.quats[run.success], omega),
    }
    return _finish(task, V, rows, run.success[:P].astype(int).tolist(), extra)


def run_part(task: dict) -> dict:
    return run_paper(task) if task["kind"] == "paper" else run_adaptive_part(task)


# --------------------------------------------------------------------------- references


def subset_reference(
    ref: str, work: Path, name: str, step: float, level: int, jobs: int, n_chunks: int, seed: int = 0
) -> tuple[Path, dict]:
    """R of ``n_chunks`` grid chunks (the first of a seeded permutation of all chunks), else of all of them.

    Chunks are computed by the sampler comparison's own code into its cache layout
    (bench/experiment/reference.py: the same chunk files and done-markers, so a full reference
    run later reuses them). A chunk is a block of ~9 whole orientations (every lattice position of
    each), so a random subset of chunks is R restricted to a random subset of orientations: its
    verified cov1 estimates R's. Writes ``prepared_subset_<n>_<seed>.npz`` (positions, quats of R).
    Returns (npz path, meta: poses, simulated, CPU-s, chunks, |R|).
    """
    from experiment import reference as er

    from graspgrid.geometry.grid import GridPlan
    from graspgrid.io.chunkio import read_chunk
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.scoring.reference import reference_from_chunks

    obj = resolve_object(ref)
    spec = er.grid_spec(step, level)
    sim_hash = er.sim_spec_for(spec).content_hash()
    d = er.reference_dir(
        work, name, step, level, settings_hash({"object": obj.object_id, "grid": spec.content_hash(), "sim": sim_hash})[:12]
    )
    plan = GridPlan.build(obj.bounds, spec)
    full = n_chunks <= 0 or n_chunks >= plan.num_chunks
    pick = (
        list(range(plan.num_chunks))
        if full
        else sorted(int(k) for k in np.random.default_rng(seed).permutation(plan.num_chunks)[:n_chunks])
    )
    out = d / ("prepared_full.npz" if full else f"prepared_subset_{n_chunks}_{seed}.npz")
    meta_path = out.with_suffix(".json")
    meta = read_json(meta_path)
    if meta is not None and meta.get("chunks") == pick and out.is_file():
        return out, meta
    done_dir = d / "done"
    done_dir.mkdir(parents=True, exist_ok=True)
    todo = [k for k in pick if read_json(done_dir / f"chunk-{k:06d}.json") is None]
    t0 = time.perf_counter()
    if todo:
        print(f"[reference] {name}: {len(todo)} of {len(pick)} chunks to do ({plan.total:,} poses in {plan.num_chunks} chunks)", flush=True)
        with ProcessPoolExecutor(max_workers=max(1, jobs), initializer=er._init, initargs=(ref, step, level)) as pool:
            futures = [pool.submit(er._process, k, str(d / "chunks")) for k in todo]
            for i, fut in enumerate(as_completed(futures)):
                r = fut.result()
                write_json_atomic(done_dir / f"chunk-{r['chunk']:06d}.json", r)
                print(f"[reference] {name}: {i + 1}/{len(todo)} chunks, {time.perf_counter() - t0:.0f} s", flush=True)
    stats = [read_json(done_dir / f"chunk-{k:06d}.json") for k in pick]
    files = [next((d / "chunks").rglob(f"chunk-{k:08d}.parquet")) for k in pick]
    R = reference_from_chunks(((f, *read_chunk(f)) for f in files), str(d))
    if R.labels != "simulated":
        raise RuntimeError(f"reference {d} is not simulated")
    from experiment.settings import save_npz_atomic

    save_npz_atomic(out, positions=R.positions, quats=R.quats)
    meta = {
        "key": settings_hash({"dir": str(d.name), "chunks": pick}),
        "chunks": pick,
        "num_chunks": plan.num_chunks,
        "poses": sum(s["poses"] for s in stats),
        "grid_poses": plan.total,
        "simulated": sum(s["simulated"] for s in stats),
        "cpu_s": round(sum(s["cpu_s"] for s in stats), 1),
        "reference_size": len(R),
    }
    write_json_atomic(meta_path, meta)
    return out, meta


# --------------------------------------------------------------------------- driver


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    a = ap.add_argument
    a("--objects", default=DESIGN, help=f"design objects (default {DESIGN})")
    a("--heldout", default=HELDOUT, help=f"held-out objects, not used while designing (default {HELDOUT})")
    a("--step", type=float, default=0.02)
    a("--level", type=int, default=2)
    a("--paper-cap", type=int, default=100_000, help="simulations per paper configuration at most (default 100,000)")
    a("--adaptive-cap", type=int, default=60_000, help="simulations per adaptive variant at most (default 60,000)")
    a("--paper-batch", type=int, default=2000)
    a("--batch", type=int, default=500, help="adaptive batch size (default 500)")
    a("--prefix", type=int, default=2000, help="first simulations of every part fully simulated (precision, cov3, spread)")
    a("--target", type=float, default=0.8, help="the JSON line's target (share of R; one of 0.5, 0.8)")
    a("--json-eps", choices=("20", "ref"), default="20", help="ε of the JSON line: 20 mm-deg or the reference-derived one (default 20)")
    a("--configs", default="", help="';'-separated paper configurations (default all seven; 'none' for none)")
    a("--variants", default=",".join(VARIANTS), help=f"adaptive variants (default {','.join(VARIANTS)})")
    a(
        "--heldout-variants",
        default="adaptive,adaptive-explore-only",
        help="adaptive variants on the held-out objects (default adaptive,adaptive-explore-only)",
    )
    a("--seed", type=int, default=0)
    a("--jobs", type=int, default=2)
    a("--quick", action="store_true", help="caps 12,000 simulations per part, 16 reference chunks per object")
    a("--ref-chunks", type=int, default=0, help="grid chunks of each reference (a seeded random subset; 0 = all; --quick: 16)")
    a("--references-only", action="store_true", help="build the references and stop")
    a("--cached-only", action="store_true", help="only aggregate the parts earlier runs finished (the others are listed as missing)")
    a("--ref-work", type=Path, default=Path("results/compare_samplers"), help="the references' cache (shared with compare_samplers)")
    a("--out", type=Path, default=Path("results/adaptive"))
    a("--docs", type=Path, default=Path("docs/adaptive_sampler"))
    args = ap.parse_args(argv)
    if args.quick:
        args.paper_cap, args.adaptive_cap = 12_000, 12_000
        args.ref_chunks = args.ref_chunks or 16
    if min(args.paper_cap, args.adaptive_cap, args.paper_batch, args.batch, args.jobs) < 1 or args.prefix < 0:
        ap.error("caps, batch sizes and --jobs must be >= 1, --prefix >= 0")
    if args.target not in TARGETS:
        ap.error(f"--target must be one of {TARGETS}")
    return args


def build_tasks(args, objects) -> list[dict]:
    from graspgrid.samplers import CONFIGURATIONS
    from graspgrid.scoring.evaluation_spec import reference_resolution
    from graspgrid.scoring.metrics import mm_deg, omega_value, to_mm_deg

    omega = omega_value("paper")
    ref_eps_mm = float(to_mm_deg(reference_resolution(args.step, args.level, omega), omega))
    eps_mm = [EPS_MM, round(ref_eps_mm, 6)]
    configs = [c.strip() for c in args.configs.split(";") if c.strip()] or list(CONFIGURATIONS)
    if configs == ["none"]:
        configs = []

    def names(text):
        return [v.strip() for v in text.split(",") if v.strip() and v.strip() != "none"]

    variants, heldout_variants = names(args.variants), names(args.heldout_variants)
    for c in configs:
        if c not in CONFIGURATIONS:
            die(f"adaptive: unknown configuration {c!r}; known: {list(CONFIGURATIONS)}")
    for v in variants + heldout_variants:
        if v not in VARIANTS:
            die(f"adaptive: unknown variant {v!r}; known: {list(VARIANTS)}")
    tasks = []
    for o in objects:
        common = {
            "ref": o["ref"],
            "name": o["name"],
            "prepared": str(o["prepared"]),
            "eps_mm": eps_mm,
            "eps": [mm_deg(e, omega) for e in eps_mm],
            "seed": args.seed,
            "prefix": args.prefix,
        }
        items = [("paper", c, *CONFIGURATIONS[c], args.paper_cap, args.paper_batch) for c in configs]
        items += [
            ("adaptive", v, "adaptive", VARIANTS[v], args.adaptive_cap, args.batch)
            for v in (heldout_variants if o["heldout"] else variants)
        ]
        for kind, label, sampler, params, cap, batch in items:
            t = {**common, "kind": kind, "label": label, "sampler": sampler, "params": dict(params), "cap": cap, "batch": batch}
            t["key"] = settings_hash({"v": CACHE_VERSION, "prep": o["prepared_key"], **{k: v for k, v in t.items() if k != "prepared"}})
            t["file"] = str(args.out / o["name"] / f"{safe_name(label)}.json")
            tasks.append(t)
    slow = ("uniform", "zhou", "approach(0,pi)")
    return sorted(tasks, key=lambda t: (t["label"] not in slow, t["kind"] != "adaptive"))


def summarize(args, objects, parts, e_key: str) -> dict:
    """Per object, at ε key ``e_key``: sims / CPU to 50 / 80 % of the adaptive sampler and the best paper configuration, the ratio."""
    out = {}
    for o in objects:
        ps = {p["label"]: p for p in parts if p["object"] == o["name"]}
        row = {"heldout": o["heldout"], "reference_size": next(iter(ps.values()))["reference_size"] if ps else None, "targets": {}}
        for fr in TARGETS:
            f = f"{fr:g}"
            paper = {lab: p["sims_to"][e_key][f] for lab, p in ps.items() if p["kind"] == "paper"}
            reached = {k: v for k, v in paper.items() if v is not None}
            best = min(reached, key=reached.get) if reached else None
            ad = ps.get("adaptive")
            n_ad = ad["sims_to"][e_key][f] if ad else None
            row["targets"][f] = {
                "best_paper": reached.get(best) if best else None,
                "best_paper_sampler": best,
                "adaptive": n_ad,
                "ratio": (reached[best] / n_ad) if best and n_ad else None,
                # best paper not reached within its cap: the ratio is at least cap / adaptive
                "ratio_lower_bound": (args.paper_cap / n_ad) if (best is None and n_ad) else None,
                "cpu_best_paper": ps[best]["cpu_to"][e_key][f] if best else None,
                "cpu_adaptive": ad["cpu_to"][e_key][f] if ad else None,
            }
        out[o["name"]] = row
    return out


def write_table(args, objects, parts, summary, path: Path) -> None:
    e_keys = list(parts[0]["sims_to"]) if parts else []
    lines = [
        f"Verified cov1 (held grasps only), ω = paper. Caps: paper {args.paper_cap:,}, adaptive {args.adaptive_cap:,} simulations; '–' = not reached within the cap.",
        "",
    ]
    for o in objects:
        lines += [f"### {o['name']}{' (held out)' if o['heldout'] else ''} — |R| = {summary[o['name']]['reference_size']:,}", ""]
        hdr = "| sampler | precision | " + " | ".join(
            f"sims to {int(100 * fr)} % @{e} | CPU-s to {int(100 * fr)} % @{e}" for e in e_keys for fr in TARGETS
        )
        hdr += (
            " | "
            + " | ".join(f"cov1 @{e} at the end" for e in e_keys)
            + " | CPU-s at the end | cov3 (first sims) | mean pairwise ρ [mm-deg] | sims run |"
        )
        lines += [hdr, "|" + " --- |" * (hdr.count("|") - 1)]
        for p in (p for p in parts if p["object"] == o["name"]):
            cells = []
            for e in e_keys:
                for fr in TARGETS:
                    n, c = p["sims_to"][e][f"{fr:g}"], p["cpu_to"][e][f"{fr:g}"]
                    cells += [f"{n:,}" if n else "–", f"{c:,.0f}" if c is not None else "–"]
            last = p["rows"][-1] if p["rows"] else {"cov1": [0.0] * len(e_keys), "cpu_s": 0.0}
            cells += [f"{100 * c:.1f} %" for c in last["cov1"]] + [f"{last['cpu_s']:,.0f}"]
            dv = p.get("diversity_prefix", {})
            prec = p.get("precision")
            sp = dv.get("mean_pairwise_rho_mm_deg")
            lines.append(
                f"| `{p['label']}` | {100 * prec:.1f} % | "
                + " | ".join(cells)
                + f" | {dv.get('cov3', float('nan')):.3f} | {sp:.0f} | {p['sims']:,} |"
                if prec is not None and sp is not None
                else f"| `{p['label']}` | – | " + " | ".join(cells) + f" | – | – | {p['sims']:,} |"
            )
        lines.append("")
    path.write_text("\n".join(lines) + "\n")


def plot(objects, parts, docs: Path, e_index: int, name: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(objects), 2, figsize=(13, 3.6 * len(objects)), squeeze=False)
    labels = list(dict.fromkeys(p["label"] for p in parts))
    for r, o in enumerate(objects):
        for p in (p for p in parts if p["object"] == o["name"]):
            i = labels.index(p["label"])
            n = [x["sims"] for x in p["rows"]]
            c = [x["cpu_s"] for x in p["rows"]]
            v = [100 * x["cov1"][e_index] for x in p["rows"]]
            kw = {
                "color": f"C{i % 10}",
                "lw": 2.2 if p["label"] == "adaptive" else 1.2,
                "ls": "-" if p["kind"] == "paper" or p["label"] == "adaptive" else "--",
                "label": p["label"],
            }
            axes[r, 0].plot(n, v, **kw)
            axes[r, 1].plot(c, v, **kw)
        e = parts[0]["sims_to"] and list(parts[0]["sims_to"])[e_index]
        for c, xl in enumerate(("simulations", "CPU-seconds (sampling + filtering + simulation + model)")):
            ax = axes[r, c]
            ax.set_xscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel(f"verified cov1 @ {e} mm-deg [%]")
            ax.set_title(f"{o['name']}{' (held out)' if o['heldout'] else ''}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            for fr in TARGETS:
                ax.axhline(100 * fr, color="k", lw=0.6, ls=":")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(docs / name, dpi=90)
    plt.close(fig)
    return name


def main(argv=None) -> None:
    args = parse_args(argv)
    t0 = time.perf_counter()
    objects = [{"ref": r, "name": name_of(r), "heldout": False} for r in refs(args.objects)]
    objects += [{"ref": r, "name": name_of(r), "heldout": True} for r in refs(args.heldout)]
    if not objects:
        die("adaptive: no objects")
    ref_times = {}
    for o in objects:
        c = time.perf_counter()
        try:
            o["prepared"], meta = subset_reference(
                o["ref"], args.ref_work, o["name"], args.step, args.level, args.jobs, args.ref_chunks, args.seed
            )
        except Exception as e:  # a missing mesh is the user's to fix
            die(f"adaptive: reference of {o['ref']}: {type(e).__name__}: {e}")
        o["prepared_key"] = meta["key"]
        ref_times[o["name"]] = {
            **{k: v for k, v in meta.items() if k != "chunks"},
            "chunks_used": len(meta["chunks"]),
            "wall_s_this_run": round(time.perf_counter() - c, 1),
        }
        print(
            f"[reference] {o['name']}: |R| = {meta['reference_size']:,} from {len(meta['chunks'])} of {meta['num_chunks']} chunks "
            f"({meta['poses']:,} of {meta['grid_poses']:,} poses, {meta['simulated']:,} simulated, {meta['cpu_s']:,.0f} CPU-s)",
            flush=True,
        )
    if args.references_only:
        print(json.dumps({"bench": "adaptive", "references": ref_times}))
        return
    tasks = build_tasks(args, objects)
    if args.cached_only:  # aggregate what earlier runs finished; name the rest
        have = [t for t in tasks if (read_json(Path(t["file"])) or {}).get("key") == t["key"]]
        for t in tasks:
            if t not in have:
                print(f"[missing] {t['name']} {t['label']}: not computed (--cached-only)", flush=True)
        tasks = have
    print(f"[parts] {len(tasks)} parts in {args.jobs} processes", flush=True)
    parts = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futs = {pool.submit(run_part, t): t for t in tasks}
        for f in as_completed(futs):
            p = f.result()
            parts.append(p)
            s20 = p["sims_to"][f"{EPS_MM:g}"]
            print(
                f"[part] {p['object']:16s} {p['label']:24s} sims {p['sims']:>7,}  to 50 %: {s20['0.5'] or '–'}  to 80 %: {s20['0.8'] or '–'}",
                flush=True,
            )
    parts.sort(key=lambda p: (p["object"], p["kind"] != "adaptive", p["label"]))
    e_keys = list(parts[0]["sims_to"])
    summaries = {e: summarize(args, objects, parts, e) for e in e_keys}
    json_eps = e_keys[0] if args.json_eps == "20" else e_keys[-1]
    summary = summaries[json_eps]
    args.docs.mkdir(parents=True, exist_ok=True)
    figs = [plot(objects, parts, args.docs, 0, "coverage.png"), plot(objects, parts, args.docs, 1, "coverage_eps35.png")]
    write_table(args, objects, parts, summaries[e_keys[0]], args.docs / "table.md")
    settings = {
        k: getattr(args, k)
        for k in ("step", "level", "paper_cap", "adaptive_cap", "paper_batch", "batch", "prefix", "seed", "jobs", "quick", "target")
    }
    results = {
        "bench": "adaptive",
        "command": " ".join(["bench/adaptive.py"] + (argv or sys.argv[1:])),
        "settings": settings,
        "references": ref_times,
        "summary": summaries,
        "json_eps_mm_deg": json_eps,
        "parts": parts,
    }
    results["wall_s"] = round(time.perf_counter() - t0, 1)
    results["machine"] = {"cpus": os.cpu_count(), "loadavg_at_end": [round(x, 2) for x in os.getloadavg()]}
    (args.docs / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    f = f"{args.target:g}"
    objs, ratios, lower = {}, [], False
    for name, row in summary.items():
        t = row["targets"][f]
        ratio = t["ratio"] if t["ratio"] is not None else t["ratio_lower_bound"]
        objs[name] = {
            "target": args.target,
            "eps_mm_deg": float(json_eps),
            "heldout": row["heldout"],
            "sims_to_target": {"adaptive": t["adaptive"], "best_paper": t["best_paper"], "best_paper_sampler": t["best_paper_sampler"]},
            "ratio": None if ratio is None else round(ratio, 3),
            "ratio_is_lower_bound": t["ratio"] is None and ratio is not None,
        }
        if ratio is None:
            ratios.append(0.0)  # the adaptive sampler did not reach the target: no ratio to claim
        else:
            ratios.append(ratio)
            lower |= t["ratio"] is None
    for name, o in objs.items():
        print(f"[summary] {name:16s} {json.dumps(o)}", flush=True)
    print(f"[figures] {', '.join(str(args.docs / x) for x in figs)}; wall {results['wall_s']:.0f} s", flush=True)
    print(
        json.dumps(
            {
                "bench": "adaptive",
                "objects": objs,
                "min_ratio": round(min(ratios), 3) if ratios else None,
                "min_ratio_is_lower_bound": lower,
            }
        )
    )


if __name__ == "__main__":
    main()
