"""Coverage metrics at scale: 1 M reference grasps vs 3 M samples, exact ρ, and brute-force agreement.

Data (stated, not hidden): real object, synthetic pose sets of the right shape. On the YCB
mug, the reference is 1 M approach(0, π) candidates snapped to the dense grid's cells
(5 mm lattice × L = 3 Hopf orientations) — grid grasps that crowd the surface the way a
feasible reference does — and the samples are 3 M approach(π/2, 0) candidates; neither
is filtered (filtering is not what is timed). Falls back to the built-in box without
../shared/data.

Timed (ρ under --omega, default the paper's π/360 rad per mm; ε in mm-deg under it): cov1
at ε = 5, 10, 20 mm-deg (``PoseIndex.nearest`` in threshold mode: every decision ρ ≤ ε
exact, via an approximate-NN witness/lower bound and per-ε certification; the cov1
decisions are compared with brute force below), cell coverage (grid cells), and with
--exact also the paper's cov2 / cov3 (exact uncapped nearest sample of every reference)
and assignment coverage (exact nearest reference of every sample), index builds
included. Brute force: exact ρ of a random subsample of reference grasps against all
samples, compared with the fast distances. Last line: one JSON object. Options: --refs N
--samples M --brute K --workers W --omega NAME|RAD_PER_M --exact.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--refs", type=int, default=1_000_000)
    ap.add_argument("--samples", type=int, default=3_000_000)
    ap.add_argument("--brute", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--object", default="ycb:025_mug")
    ap.add_argument(
        "--exact",
        action="store_true",
        help="also time cov2/cov3 (exact uncapped nearest sample of every reference) and assignment coverage",
    )
    ap.add_argument("--omega", default="paper", help="ρ's weight: paper, graspgrid-v1 or rad/m")
    args = ap.parse_args()

    from graspgrid.errors import UnreadableMeshError
    from graspgrid.geometry.so3 import so3_grid
    from graspgrid.grippers.builtins import franka_panda
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.samplers import make_sampler
    from graspgrid.scoring.metrics import (
        GridCells,
        PoseIndex,
        cell_coverage,
        cell_keys,
        cov1,
        cov2_from_distances,
        cov3_from_distances,
        mm_deg,
        omega_value,
        rho,
        within,
    )

    try:
        obj = resolve_object(args.object)
    except UnreadableMeshError:
        obj = resolve_object("builtin:box")
    g = franka_panda()
    grid_q = so3_grid(3)
    cells = GridCells(0.005, grid_q)

    t0 = time.perf_counter()
    rp, rq, _ = make_sampler("approach", obj, g, seed=1, params={"alpha": 0, "beta": np.pi}).candidates(args.refs)
    o, ijk = cells.assign(rp, rq)
    ref_keys, first = np.unique(cell_keys(o, ijk, len(grid_q)), return_index=True)
    rp, rq = ijk[first] * 0.005, grid_q[o[first]]
    sp, sq, _ = make_sampler("approach", obj, g, seed=2, params={"alpha": np.pi / 2, "beta": 0}).candidates(args.samples)
    t_data = time.perf_counter() - t0
    print(f"data: {len(rp)} distinct grid references, {len(sp)} samples ({t_data:.1f} s)", flush=True)

    omega = omega_value(args.omega)
    eps = [mm_deg(5, omega), mm_deg(10, omega), mm_deg(20, omega)]
    load0 = os.getloadavg()
    c0 = time.process_time()
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    sidx = PoseIndex(sp, sq, omega=omega, workers=args.workers)
    t_build = time.perf_counter() - t0
    d, _ = sidx.nearest(rp, rq, max_distance=max(eps), thresholds=eps)
    t_cov1 = time.perf_counter() - t0
    cpu_cov1 = time.process_time() - cpu0
    c1 = cov1(d, eps)
    print(f"cov1: build {t_build:.1f} s, total {t_cov1:.1f} s: {dict(zip(['5mm', '10mm', '20mm'], c1))}", flush=True)

    t0 = time.perf_counter()
    cc = cell_coverage(ref_keys, cells.keys(sp, sq))
    t_cell = time.perf_counter() - t0
    print(f"cell coverage: {t_cell:.1f} s: {cc}", flush=True)

    rng = np.random.default_rng(0)
    pick = rng.choice(len(rp), size=min(args.brute, len(rp)), replace=False)
    t0 = time.perf_counter()
    full, _ = sidx.nearest(rp[pick], rq[pick])
    brute = np.full(len(pick), np.inf)
    for s in range(0, len(sp), 20_000):
        D = rho(rp[pick][:, None], rq[pick][:, None], sp[None, s : s + 20_000], sq[None, s : s + 20_000], omega=omega)
        brute = np.minimum(brute, D.min(axis=1))
    capped = np.where(within(brute, max(eps)), brute, np.inf)
    agree_capped = bool(all(np.array_equal(within(capped, e), within(d[pick], e)) for e in eps))
    err = float(np.abs(full - brute).max())
    print(f"brute force on {len(pick)} references: max |fast - brute| = {err:.3g} rad ({time.perf_counter() - t0:.1f} s)")

    c2 = c3 = ca = t_cov23 = t_assign = cpu_cov23 = None
    if args.exact:
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        dx, _ = sidx.nearest(rp, rq)  # exact, uncapped: the paper's cov2 / cov3
        c2, c3 = cov2_from_distances(dx), cov3_from_distances(dx)
        t_cov23 = time.perf_counter() - t0
        cpu_cov23 = time.process_time() - cpu0
        print(f"cov2 / cov3: {t_cov23:.1f} s: {c2} / {c3}", flush=True)
        t0 = time.perf_counter()
        _, nn = PoseIndex(rp, rq, omega=omega, workers=args.workers).nearest(sp, sq)
        ca = len(np.unique(nn)) / len(rp)
        t_assign = time.perf_counter() - t0
        print(f"assignment coverage: {t_assign:.1f} s: {ca}", flush=True)
    cpu = time.process_time() - c0
    load = os.getloadavg()
    print(
        json.dumps(
            {
                "bench": "metrics",
                "object": obj.name,
                "references": int(len(rp)),
                "samples": int(len(sp)),
                "workers": args.workers,
                "omega": omega,
                "eps_rad": eps,
                "cov1": [float(v) for v in c1],
                "cov2": c2,
                "cov3": c3,
                "cell_coverage": cc,
                "assignment_coverage": ca,
                "seconds": {
                    "cov1_incl_build": t_cov1,
                    "index_build": t_build,
                    "cell_coverage": t_cell,
                    "cov2_cov3_exact_nearest": t_cov23,
                    "assignment_coverage_incl_build": t_assign,
                },
                "cpu_seconds": {"cov1_incl_build": cpu_cov1, "cov2_cov3_exact_nearest": cpu_cov23, "all_metrics": cpu},
                "cov1_seconds_if_2_dedicated_cores (cpu/2)": cpu_cov1 / 2,
                "goal_seconds": 120,
                "meets_goal_cov1_wall": t_cov1 <= 120,
                "meets_goal_cov1_cpu_over_2": cpu_cov1 / 2 <= 120,
                "brute_force": {
                    "references": int(len(pick)),
                    "max_abs_diff_rad": err,
                    "exact_nearest_agrees": err <= 1e-12,
                    "cov1_decisions_agree": agree_capped,
                },
                "loadavg_at_start": [round(x, 2) for x in load0],
                "loadavg_at_end": [round(x, 2) for x in load],
                "cpu_count": os.cpu_count(),
            }
        )
    )


if __name__ == "__main__":
    main()
