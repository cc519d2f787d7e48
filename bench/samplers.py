"""Feasible samples per second per core of every sampler configuration on YCB objects (mug, sugar box, scissors).

Each configuration draws N feasible samples (a sample counts only if it passes the
collision and empty filters) with one thread (OMP/BLAS pinned to 1), timed in process
CPU seconds, so the figure is per core; building the filter per object is reported
separately. The filter is `graspgrid sample`'s (graspgrid.filtering.make_filter with poses="scattered"): exact collision
certificates for scattered poses, then graspgrid.filtering.fast's filter when importable (for scattered sampler
poses it defers to the reference FCL filter, which gives the same outcomes), else the
reference filter.

Baseline: graspsampling-py (the paper's sampler library) is not installable here (not on
PyPI), so its figures are quoted, not measured: on these objects uniform 1.2–2.5/s,
approach(0,0) 40–141/s, antipodal(π/6) 26–117/s feasible samples per core. The quoted
ranges do not say which object gave which end, so ``speedup_vs_best_baseline`` divides by
the top of the range (conservative) and ``speedup_vs_worst_baseline`` by the bottom.
Last line: one JSON object. Needs ../shared/data/ycb (or GRASPGRID_YCB_DIR); without it the
JSON line says ``skipped``.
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
    args = ap.parse_args()

    from graspgrid.errors import UnreadableMeshError
    from graspgrid.filtering import make_filter
    from graspgrid.grippers.builtins import franka_panda
    from graspgrid.objects.catalog import resolve_object, ycb_mesh_path
    from graspgrid.samplers import CONFIGURATIONS, draw_feasible, make_sampler

    g = franka_panda()
    rows: dict[str, dict] = {}
    build: dict[str, float] = {}
    try:
        for name in args.objects:
            ycb_mesh_path(name)
    except UnreadableMeshError as e:
        print(json.dumps({"bench": "samplers", "skipped": str(e)}))
        return
    for name in args.objects:
        obj = resolve_object(f"ycb:{name}")
        c0 = time.process_time()
        filt = make_filter(obj, g, poses="scattered")
        build[name] = time.process_time() - c0
        for label, (sampler, params) in CONFIGURATIONS.items():
            variants = [("none", label)] + ([(args.qmc, f"{label}+{args.qmc}")] if args.qmc != "none" else [])
            for kind, key in variants:
                n = max(20, args.n // 5) if sampler in ("uniform", "zhou") else args.n
                s = make_sampler(sampler, obj, g, seed=0, params={**params, "qmc": kind})
                r = draw_feasible(s, filt, n)
                rate = n / r.cpu_seconds
                rows.setdefault(key, {})[name] = round(rate, 1)
                print(
                    f"{name:14s} {key:26s} {rate:9.1f} feasible/s/core  ({n} of {r.attempts} attempts, "
                    f"{r.cpu_seconds:.2f} cpu-s, {n / r.attempts:.4f} feasible share)",
                    flush=True,
                )
    speedup, speedup_lo = {}, {}
    for key, (lo, hi) in BASELINE.items():
        ours = rows[key]
        speedup[key] = {o: round(v / hi, 1) for o, v in ours.items()}
        speedup_lo[key] = {o: round(v / lo, 1) for o, v in ours.items()}
    print(
        json.dumps(
            {
                "bench": "samplers",
                "unit": "feasible samples per second per core (process CPU time, 1 thread)",
                "objects": list(args.objects),
                "feasible_per_s_per_core": rows,
                "filter_build_cpu_s": build,
                "filter": f"{type(filt).__name__}({type(filt.inner).__name__})",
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
