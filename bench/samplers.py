"""Feasible samples per second per core of every sampler configuration on YCB objects (mug, sugar box, scissors).

Each configuration draws N feasible samples (a sample counts only if it passes the
collision and empty filters) with one thread (OMP/BLAS pinned to 1), timed in process
CPU seconds, so the figure is per core; building the filter per object is reported
separately. The filter is `graspgrid sample`'s (graspgrid.filtering.make_filter with poses="scattered"):
graspgrid.filtering.scattered's per-pose exact certificates (inscribed balls, per-triangle hit / clear), the
reference FCL filter only where they cannot decide (the same outcomes as the reference).

Baseline: graspsampling-py (the paper's sampler library) is not installable here (not on
PyPI), so its figures are quoted, not measured: on these objects uniform 1.2–2.5/s,
approach(0,0) 40–141/s, antipodal(π/6) 26–117/s feasible samples per core. The quoted
ranges do not say which object gave which end, so ``speedup_vs_best_baseline`` divides by
the top of the range (conservative) and ``speedup_vs_worst_baseline`` by the bottom.
``--gripper NAME [NAME ...]`` (default franka_panda) and ``--kind fast|exact [...]`` (the filter kind
of make_filter; "exact" is the reference behind inscribed-ball certificates, the pre-issue-21 path)
measure several grippers / filter kinds side by side: every configuration runs for each of them in
turn (alternating, so all see the same machine load). ``--configs`` restricts the configurations.
Last lines: one JSON object per (gripper, kind), in that order, each with
``feasible_per_s_per_core[config][object]``. Needs ../shared/data/ycb (or GRASPGRID_YCB_DIR); without it
the JSON line says ``skipped``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import time

OBJECTS = ("025_mug", "004_sugar_box", "037_scissors")
BASELINE = {"uniform": (1.2, 2.5), "approach(0,0)": (40.0, 141.0), "antipodal(pi/6,0)": (26.0, 117.0)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000, help="feasible samples per configuration (uniform/zhou: n/5)")
    ap.add_argument("--qmc", default="sobol", help="quasi-random variant also measured (none to skip)")
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), help="YCB object names")
    ap.add_argument("--gripper", nargs="+", default=["franka_panda"], help="built-in gripper name(s), measured alternately")
    ap.add_argument("--kind", nargs="+", default=["fast"], choices=["fast", "exact"], help="make_filter kind(s)")
    ap.add_argument("--configs", nargs="+", default=None, help="sampler configurations (default: all)")
    args = ap.parse_args()

    from graspgrid.errors import UnreadableMeshError
    from graspgrid.filtering import make_filter
    from graspgrid.grippers.builtins import builtin_gripper
    from graspgrid.objects.catalog import resolve_object, ycb_mesh_path
    from graspgrid.samplers import CONFIGURATIONS, draw_feasible, make_sampler

    combos = [(gname, kind) for gname in args.gripper for kind in args.kind]
    grippers = {gname: builtin_gripper(gname) for gname in args.gripper}
    configs = {k: v for k, v in CONFIGURATIONS.items() if args.configs is None or k in args.configs}
    rows: dict[tuple, dict[str, dict]] = {c: {} for c in combos}
    build: dict[tuple, dict[str, float]] = {c: {} for c in combos}
    names: dict[tuple, str] = {}
    try:
        for name in args.objects:
            ycb_mesh_path(name)
    except UnreadableMeshError as e:
        print(json.dumps({"bench": "samplers", "skipped": str(e)}))
        return
    for name in args.objects:
        obj = resolve_object(f"ycb:{name}")
        filters = {}
        for c in combos:
            c0 = time.process_time()
            filters[c] = filt = make_filter(obj, grippers[c[0]], c[1], poses="scattered")
            build[c][name] = round(time.process_time() - c0, 2)
            names[c] = f"{type(filt).__name__}({type(filt.inner).__name__})"
        for label, (sampler, params) in configs.items():
            variants = [("none", label)] + ([(args.qmc, f"{label}+{args.qmc}")] if args.qmc != "none" else [])
            for qmc, key in variants:
                n = max(20, args.n // 5) if sampler in ("uniform", "zhou") else args.n
                for c in combos:  # alternating: every gripper / kind sees the same machine load
                    g = grippers[c[0]]
                    s = make_sampler(sampler, obj, g, seed=0, params={**params, "qmc": qmc})
                    r = draw_feasible(s, filters[c], n)
                    rate = n / r.cpu_seconds
                    rows[c].setdefault(key, {})[name] = round(rate, 1)
                    print(
                        f"{name:14s} {c[0]:18s} {c[1]:5s} {key:26s} {rate:9.1f} feasible/s/core  ({n} of {r.attempts} "
                        f"attempts, {r.cpu_seconds:.2f} cpu-s, {n / r.attempts:.4f} feasible share)",
                        flush=True,
                    )
    for c in combos:
        _report(args, c, rows[c], build[c], names[c])


def _report(args, combo: tuple[str, str], rows: dict[str, dict], build: dict[str, float], filter_name: str) -> None:
    speedup, speedup_lo = {}, {}
    for key, (lo, hi) in BASELINE.items():
        if key not in rows:
            continue
        ours = rows[key]
        speedup[key] = {o: round(v / hi, 1) for o, v in ours.items()}
        speedup_lo[key] = {o: round(v / lo, 1) for o, v in ours.items()}
    print(
        json.dumps(
            {
                "bench": "samplers",
                "gripper": combo[0],
                "filter_kind": combo[1],
                "unit": "feasible samples per second per core (process CPU time, 1 thread)",
                "objects": list(args.objects),
                "feasible_per_s_per_core": rows,
                "filter_build_cpu_s": build,
                "filter": filter_name,
                "baseline_graspsampling_py_per_s_per_core (quoted, not measured here)": BASELINE,
                "speedup_vs_best_baseline": speedup,
                "speedup_vs_worst_baseline": speedup_lo,
                "goal_speedup": 50,
                "meets_goal_vs_best_baseline": {k: all(v >= 50 for v in d.values()) for k, d in speedup.items()},
                "meets_goal_vs_worst_baseline": {k: all(v >= 50 for v in d.values()) for k, d in speedup_lo.items()},
                "loadavg_at_end": [round(x, 2) for x in os.getloadavg()],
            }
        )
    )


if __name__ == "__main__":
    main()
