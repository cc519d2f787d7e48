"""Simulation fidelity: graspgrid's MuJoCo labels against FleX's on an ACRONYM object.

Simulates the grasps of the ACRONYM calibration object (``/work/shared/data/acronym``: a
table, 2,000 grasps with FleX labels) in the object's own frame, exactly as the file gives
them, and compares ``object_in_gripper`` with FleX's: agreement, TPR (FleX successes we
also hold), TNR (FleX failures we also drop), both success rates, unstable grasps, and the
Spearman rank correlation of each ``object_motion_*`` record with FleX's (grasps that are
ok in our run). Optionally also simulates feasible grid grasps of YCB objects (no FleX
labels there: success rate and unstable count only).

Options: ``--n`` (the first n grasps of a fixed random permutation, so subsets nest),
``--spec-json FILE`` and ``--set key=value`` (spec overrides, ``decomposition.key=value``
for the decomposition) for sensitivity studies, ``--translate X Y Z`` (move object and
grasps together by metres; labels must not change), ``--extra ycb:NAME`` (repeatable),
``--plot PNG`` (confusion matrix and per-width agreement), ``--by-width`` (agreement per 10 mm bin
of the width of the part between the pads, and how often FleX labels near-duplicate grasps alike).

The last line of the output is one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from graspgrid.io.acronym import acronym_mesh_path, read_acronym  # noqa: E402
from graspgrid.objects.catalog import resolve_object  # noqa: E402
from graspgrid.simulation import GraspSimulator, SimulationSpec  # noqa: E402

DEFAULT_H5 = ROOT.parent / "shared" / "data" / "acronym" / "Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5"
MOTION = {
    "object_motion_during_closing_linear": "closing_linear",
    "object_motion_during_closing_angular": "closing_angular",
    "object_motion_during_shaking_linear": "shaking_linear",
    "object_motion_during_shaking_angular": "shaking_angular",
}


def _parse_value(v: str):
    try:
        return json.loads(v)
    except ValueError:
        return v


def build_spec(spec_json: str | None, sets: list[str], base: dict | None = None) -> SimulationSpec:
    """The default spec (or ``base``), then the JSON file's fields, then ``key=value`` overrides."""
    d = dict(base or SimulationSpec().to_dict())
    if spec_json:
        d.update(json.loads(Path(spec_json).read_text()))
    dec = dict(d.get("decomposition") or {})
    for kv in sets:
        k, v = kv.split("=", 1)
        if k.startswith("decomposition."):
            dec[k.split(".", 1)[1]] = _parse_value(v)
        else:
            d[k] = _parse_value(v)
            if k == "gripper":
                d.pop("gripper_hash", None)  # the base's gripper's geometry hash; the new gripper's is derived
    d["decomposition"] = dec
    return SimulationSpec.from_dict(d)


def subset(n_total: int, n: int | None, seed: int = 0) -> np.ndarray:
    idx = np.random.default_rng(seed).permutation(n_total)
    return np.sort(idx[: n or n_total])


def pad_width(obj, T: np.ndarray) -> np.ndarray:
    """(N,) extent [m] along the closing axis of the object's part between the pads (surface samples in the pad box)."""
    from graspgrid.grippers.builtins import franka_panda

    g = franka_panda()
    cr = g.closing_region
    import trimesh

    pts, _ = trimesh.sample.sample_surface(obj.mesh, 20000, seed=0)
    out = np.full(len(T), np.nan)
    for i, Ti in enumerate(T):
        p = (pts - Ti[:3, 3]) @ Ti[:3, :3]  # hand frame
        m = cr.contains(p)
        if m.any():
            out[i] = p[m, 0].max() - p[m, 0].min()
    return out


NEAR_ANGLE = float(np.radians(12.0))  # rad: near-duplicate orientations


def neighbour_consistency(
    T: np.ndarray, flex_ok: np.ndarray, width: np.ndarray, *, tcp_z=0.1034, max_dist=0.006, max_angle=NEAR_ANGLE, wide=0.03
) -> dict:
    """How often FleX gives two near-duplicate grasps (TCPs within max_dist [m], orientations within max_angle [rad],
    the hand's 180° symmetry about its approach axis included) the same label, for narrow and wide pairs."""
    from scipy.spatial.transform import Rotation

    tcp = T[:, :3, 3] + T[:, :3, 2] * tcp_z
    R = Rotation.from_matrix(T[:, :3, :3])
    flip = Rotation.from_euler("z", np.pi)
    same = {"narrow": [], "wide": []}
    for i in range(len(T)):
        near = np.nonzero(np.linalg.norm(tcp[i + 1 :] - tcp[i], axis=1) < max_dist)[0] + i + 1
        if not len(near):
            continue
        rel = R[i].inv() * R[near]
        ang = np.minimum(rel.magnitude(), (rel * flip).magnitude())
        for j in near[ang < max_angle]:
            same["wide" if max(width[i], width[j]) >= wide else "narrow"].append(flex_ok[i] == flex_ok[j])
    return {k: {"pairs": len(v), "same_label": round(float(np.mean(v)), 3) if v else None} for k, v in same.items()}


def compare(ours, flex: dict, sel: np.ndarray) -> dict:
    from scipy.stats import spearmanr

    y = ours.object_in_gripper.astype(bool)
    f = flex["object_in_gripper"][sel].astype(bool)
    tp, tn = int(np.sum(y & f)), int(np.sum(~y & ~f))
    out = {
        "grasps": int(len(y)),
        "agreement": round(float(np.mean(y == f)), 4),
        "tpr": round(tp / max(int(f.sum()), 1), 4),
        "tnr": round(tn / max(int((~f).sum()), 1), 4),
        "success_rate": round(float(y.mean()), 4),
        "flex_success_rate": round(float(f.mean()), 4),
        "unstable": int(ours.unstable),
        "confusion": {"tp": tp, "fp": int(np.sum(y & ~f)), "fn": int(np.sum(~y & f)), "tn": tn},
        "spearman": {},
    }
    ok = ours.status == "ok"
    for name, attr in MOTION.items():
        if name in flex:
            a, b = getattr(ours, attr)[ok], flex[name][sel][ok]
            good = np.isfinite(a) & np.isfinite(b)
            rho = spearmanr(a[good], b[good]).statistic if good.sum() > 2 else float("nan")
            out["spearman"][name] = round(float(rho), 3)
    return out


def plot(path: Path, ours, flex_ok: np.ndarray, width: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    y = ours.object_in_gripper.astype(bool)
    flex_ok = np.asarray(flex_ok, bool)
    cm = np.array([[np.sum((flex_ok == f) & (y == g)) for g in (True, False)] for f in (True, False)])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.imshow(cm, cmap="Blues")
    for i in range(2):
        for j in range(2):
            a.text(j, i, str(cm[i, j]), ha="center", va="center", fontsize=14)
    a.set_xticks([0, 1], ["held (graspgrid)", "dropped (graspgrid)"])
    a.set_yticks([0, 1], ["held (FleX)", "dropped (FleX)"])
    a.set_title(f"agreement {np.mean(y == flex_ok):.1%}")
    edges = np.arange(0, 0.085, 0.01)
    centres, agree, fs, gs = [], [], [], []
    for lo, hi in itertools.pairwise(edges):
        m = (width >= lo) & (width < hi)
        if m.sum() >= 5:
            centres.append((lo + hi) / 2 * 1000)
            agree.append(np.mean(y[m] == flex_ok[m]))
            fs.append(np.mean(flex_ok[m]))
            gs.append(np.mean(y[m]))
    b.plot(centres, agree, "o-", label="agreement")
    b.plot(centres, fs, "s--", label="FleX success")
    b.plot(centres, gs, "^--", label="graspgrid success")
    b.set_xlabel("width of the part between the pads [mm]")
    b.set_ylim(0, 1.02)
    b.legend()
    b.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_extra(ref: str, spec: SimulationSpec, n: int, threads: int) -> dict:
    sys.path.insert(0, str(ROOT / "bench"))
    from sim import feasible_grid_grasps  # bench/sim.py

    from graspgrid.geometry.grid import GridSpec

    obj = resolve_object(ref, density=spec.density)
    _, T = feasible_grid_grasps(obj, GridSpec(step=0.005, so3_level=3), n, 0)
    with GraspSimulator(obj, spec, nthread=threads) as sim:
        res = sim.simulate(T)
    return {
        "grasps": len(T),
        "success_rate": round(res.succeeded / len(T), 4),
        "unstable": res.unstable,
        "unstable_reasons": sorted({r.split(" at ")[0][:60] for r in res.reasons.values()})[:5],
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--h5", type=Path, default=DEFAULT_H5)
    p.add_argument("--n", type=int, default=None, help="grasps (a fixed random subset; default all)")
    p.add_argument("--spec-json", default=None)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--translate", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"))
    p.add_argument("--extra", action="append", default=[], metavar="ycb:NAME")
    p.add_argument("--extra-n", type=int, default=300)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--plot", type=Path, default=None)
    p.add_argument("--by-width", action="store_true", help="also report agreement per 10 mm width bin")
    args = p.parse_args()
    if not args.h5.is_file():
        print(json.dumps({"bench": "fidelity", "skipped": f"no ACRONYM file at {args.h5}"}))
        return 0
    rec = read_acronym(args.h5)
    base = {**SimulationSpec().to_dict(), "density": rec.density, "friction": rec.friction}
    spec = build_spec(args.spec_json, args.set, base)
    obj = resolve_object(str(acronym_mesh_path(rec)), scale=rec.scale, density=spec.density)
    sel = subset(len(rec), args.n)
    T = rec.transforms[sel]
    if args.translate is not None:
        import trimesh

        from graspgrid.objects.mesh import load_object

        d = np.asarray(args.translate, float)
        m = obj.mesh.copy()
        m.apply_translation(d)
        obj = load_object(
            trimesh.exchange.ply.export_ply(m, encoding="binary"), file_type="ply", scale=1.0, density=spec.density, name=obj.name
        )
        T = T.copy()
        T[:, :3, 3] += d
    with GraspSimulator(obj, spec, nthread=args.threads) as sim:
        t0, c0 = time.perf_counter(), time.process_time()
        res = sim.simulate(T)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"bench": "fidelity", "object": obj.name, **compare(res, rec.flex, sel)}
    out["unstable_reasons"] = sorted({r.split(" at ")[0][:60] for r in res.reasons.values()})[:5]
    out["held_after_closing_rate"] = round(float(np.mean(res.in_gripper_after_closing)), 4)
    out["grasps_per_s_per_core"] = round(len(T) / wall / args.threads, 1)
    out["grasps_per_cpu_second"] = round(len(T) / cpu, 1)
    flex_ok = rec.flex["object_in_gripper"][sel]
    if args.plot or args.by_width:
        width = pad_width(obj, T)
        if args.by_width:
            y = res.object_in_gripper
            bins = {}
            for lo in range(0, 80, 10):
                mk = (width * 1000 >= lo) & (width * 1000 < lo + 10)
                if mk.sum():
                    bins[f"{lo}-{lo + 10}mm"] = {
                        "n": int(mk.sum()),
                        "agreement": round(float(np.mean(y[mk] == flex_ok[mk])), 3),
                        "ours": round(float(y[mk].mean()), 3),
                        "flex": round(float(flex_ok[mk].mean()), 3),
                    }
            out["by_width"] = bins
            out["flex_neighbour_consistency"] = neighbour_consistency(T, flex_ok, width)
        if args.plot:
            plot(args.plot, res, flex_ok, width, f"{obj.name}, spec {spec.content_hash()}, {len(T)} grasps")
    for ref in args.extra:
        out.setdefault("extra", {})[ref] = run_extra(ref, spec, args.extra_n, args.threads)
    out.update(
        {
            "spec_hash": spec.content_hash(),
            "overrides": args.set,
            "translate": args.translate,
            "load_average_1min": round(os.getloadavg()[0], 2),
        }
    )
    print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
