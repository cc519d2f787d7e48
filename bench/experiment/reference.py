"""The dense reference of one object, computed chunk by chunk and resumable.

Every chunk of the grid (step [m], SO(3) level L, :class:`graspgrid.geometry.grid.GridSpec`) is
filtered and its feasible poses simulated with the default
:class:`~graspgrid.simulation.SimulationSpec` by :class:`graspgrid.pipeline.ChunkProcessor`
— the code a Ray worker runs per chunk — in ``jobs`` processes of one thread each. The
chunk file is written atomically, then a small ``done/chunk-K.json`` (counts, wall and
CPU seconds); a chunk counts as done once that file exists, so a killed run redoes at
most the chunks in flight (chunk outcomes are deterministic, so a redone chunk gives the
same file).

:func:`prepare_reference` then reads R (the feasible grid grasps held after shaking,
:func:`graspgrid.scoring.reference.load_reference`), computes robust_{ε,γ}(R) per ω
(:class:`graspgrid.scoring.robustness.GridRobustness`) and caches both in ``prepared.npz``.
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from .settings import read_json, save_npz_atomic, settings_hash, write_json_atomic

REFERENCE_CHUNK = 1 << 15  # poses per chunk: ~10 s of filtering + simulation, so a kill loses little

_PROC: dict = {}


def grid_spec(step: float, level: int):
    from graspgrid.geometry.grid import GridSpec

    return GridSpec(step=float(step), so3_level=int(level), chunk_size=REFERENCE_CHUNK)


def reference_dir(work: Path, name: str, step: float, level: int, key: str) -> Path:
    """Where a reference's chunks live; ``key`` hashes the object, grid and simulation spec, so a
    changed mesh, gripper or physics never reuses another reference's chunks."""
    return work / name / f"reference_{step * 1000:g}mm_L{level}_{key}"


def sim_spec_for(spec):
    """The default simulation spec of ``spec``'s gripper (the reference's and the precision samples')."""
    from graspgrid.simulation.spec import SimulationSpec

    return SimulationSpec(gripper=spec.gripper)


def _init(ref: str, step: float, level: int) -> None:
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.pipeline import ChunkProcessor

    obj = resolve_object(ref)
    spec = grid_spec(step, level)
    _PROC["p"] = ChunkProcessor(obj, spec, sim_spec=sim_spec_for(spec))


def _process(k: int, out: str) -> dict:
    c0, t0 = time.process_time(), time.perf_counter()
    s = _PROC["p"].process(k, out)
    return {
        "chunk": k,
        "poses": s.poses,
        "counts": s.counts,
        "simulated": s.simulated,
        "succeeded": s.succeeded,
        "filter_s": round(s.filter_seconds, 4),
        "sim_s": round(s.sim_seconds, 4),
        "wall_s": round(time.perf_counter() - t0, 4),
        "cpu_s": round(time.process_time() - c0, 4),
    }


def ensure_reference(ref: str, work: Path, name: str, step: float, level: int, jobs: int, log=print) -> dict:
    """Filter + simulate every chunk not done yet; returns the reference's summary (counts, wall/CPU seconds)."""
    from graspgrid.geometry.grid import GridPlan
    from graspgrid.objects.catalog import resolve_object

    obj = resolve_object(ref)
    spec = grid_spec(step, level)
    sim_hash = sim_spec_for(spec).content_hash()
    d = reference_dir(work, name, step, level, settings_hash({"object": obj.object_id, "grid": spec.content_hash(), "sim": sim_hash})[:12])
    plan = GridPlan.build(obj.bounds, spec)
    done_dir = d / "done"
    done_dir.mkdir(parents=True, exist_ok=True)
    done = {int(p.stem.split("-")[1]): read_json(p) for p in done_dir.glob("chunk-*.json")}
    done = {k: v for k, v in done.items() if v is not None}
    todo = [k for k in range(plan.num_chunks) if k not in done]
    t0 = time.perf_counter()
    if todo:
        log(f"[reference] {name}: {plan.total:,} poses at {step * 100:g} cm / L = {level}, {len(todo)} of {plan.num_chunks} chunks to do")
        with ProcessPoolExecutor(max_workers=max(1, jobs), initializer=_init, initargs=(ref, step, level)) as pool:
            futures = [pool.submit(_process, k, str(d / "chunks")) for k in todo]
            for i, fut in enumerate(as_completed(futures)):
                s = fut.result()
                write_json_atomic(done_dir / f"chunk-{s['chunk']:06d}.json", s)
                done[s["chunk"]] = s
                if (i + 1) % max(1, len(todo) // 20) == 0:
                    log(f"[reference] {name}: {len(done)}/{plan.num_chunks} chunks, {time.perf_counter() - t0:.0f} s")
    parts = list(done.values())
    total = lambda key: sum(p[key] for p in parts)  # noqa: E731
    return {
        "object": name,
        "ref": ref,
        "object_id": obj.object_id,
        "step": step,
        "level": level,
        "grid_hash": spec.content_hash(),
        "sim_spec_hash": sim_hash,
        "dataset": str(d / "chunks"),
        "poses": total("poses"),
        "feasible": sum(p["counts"]["feasible"] for p in parts),
        "simulated": total("simulated"),
        "sim_succeeded": total("succeeded"),
        "chunks": plan.num_chunks,
        "cpu_s": round(total("cpu_s"), 1),
        "filter_cpu_s": round(total("filter_s"), 1),
        "sim_cpu_s": round(total("sim_s"), 1),
        "wall_s_this_run": round(time.perf_counter() - t0, 1),
    }


def prepare_reference(summary: dict, omegas: dict[str, float], robust_eps_mm: float, gamma: float, log=print) -> tuple[Path, dict]:
    """Cache R and robust_{ε,γ}(R) (indices into R, per ω) in ``prepared.npz``; returns (path, stats)."""
    from graspgrid.scoring.metrics import mm_deg
    from graspgrid.scoring.reference import load_reference
    from graspgrid.scoring.robustness import GridRobustness

    d = Path(summary["dataset"]).parent
    key = settings_hash(
        {
            "grid": summary["grid_hash"],
            "sim": summary["sim_spec_hash"],
            "object": summary["object_id"],
            "omegas": omegas,
            "robust_eps_mm": robust_eps_mm,
            "gamma": gamma,
        }
    )
    meta = read_json(d / "prepared.json")
    if meta is not None and meta.get("key") == key and (d / "prepared.npz").is_file():
        return d / "prepared.npz", meta
    c0, t0 = time.process_time(), time.perf_counter()
    R = load_reference(summary["dataset"])
    if R.labels != "simulated":
        raise RuntimeError(f"reference {summary['dataset']} is not simulated")
    arrays = {"positions": R.positions, "quats": R.quats}
    robust_sizes = {}
    for wname, omega in omegas.items():
        gr = GridRobustness(R.spec.step, R.spec.orientations(), (R.orientation, R.ijk), omega=omega)
        keep = gr.robust_set(mm_deg(robust_eps_mm, omega), gamma) if len(gr.o) else np.zeros(0, np.int64)
        arrays[f"robust_{wname}"] = gr.members[keep].astype(np.int64)  # rows of R
        robust_sizes[wname] = int(len(keep))
    save_npz_atomic(d / "prepared.npz", **arrays)
    meta = {
        "key": key,
        "reference_size": len(R),
        "robust_size": robust_sizes,
        "wall_s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(time.process_time() - c0, 1),
    }
    write_json_atomic(d / "prepared.json", meta)
    log(f"[reference] {summary['object']}: |R| = {len(R):,}, robust set {robust_sizes} ({meta['wall_s']:.0f} s)")
    return d / "prepared.npz", meta
