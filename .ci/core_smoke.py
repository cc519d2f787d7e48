"""The core alone: run by .ci/core_smoke.sh in a venv with graspgrid installed without extras.

Imports every module of graspgrid (the plotting module needs the `plots` extra and must say so), checks that
nothing of the service stack or of matplotlib is installed or was imported, then runs grid -> filter ->
simulate on the built-in box: a coarse grid, one chunk filtered and written by the pipeline's ChunkProcessor,
a spread of its feasible poses simulated in MuJoCo (a fresh CoACD cache). Prints the counts; exits non-zero on
any failure.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import pkgutil
import subprocess
import sys
import tempfile
import time

# What the core must neither need nor import: the service stack, the CLI's console, plotting.
NOT_CORE = ("ray", "fastapi", "starlette", "uvicorn", "pydantic_settings", "rich", "multipart", "cachetools", "matplotlib")
# Modules of graspgrid that need an extra, and the module they miss without it.
NEEDS_EXTRA = {"graspgrid.grippers.figure": "matplotlib", "graspgrid.client": "httpx"}
STEP, LEVEL, CHUNK_SIZE, CHUNK, SIMULATE = 0.02, 0, 1024, 6, 16  # chunk 6 of the box's 14: 151 feasible poses


def check_imports() -> int:
    import graspgrid

    names = sorted(m.name for m in pkgutil.walk_packages(graspgrid.__path__, "graspgrid."))
    for name in names:
        if name in NEEDS_EXTRA:
            try:
                importlib.import_module(name)
            except ModuleNotFoundError as e:
                assert e.name == NEEDS_EXTRA[name], f"{name}: missing {e.name}, expected {NEEDS_EXTRA[name]}"
            else:
                raise AssertionError(f"{name} imported without {NEEDS_EXTRA[name]}: is the extra installed?")
            continue
        importlib.import_module(name)
    assert graspgrid.__file__ and "site-packages" in graspgrid.__file__, f"graspgrid from {graspgrid.__file__}, not the install"
    return len(names)


def check_not_core() -> None:
    present = [m for m in NOT_CORE if importlib.util.find_spec(m) is not None]
    assert not present, f"installed with the core alone: {present}"
    loaded = [m for m in sys.modules if m.split(".")[0] in NOT_CORE]
    assert not loaded, f"imported: {loaded}"


def grid_filter_simulate(out: str) -> dict:
    import numpy as np

    from graspgrid.geometry.grid import GridPlan, GridSpec
    from graspgrid.geometry.transforms import poses_to_matrices
    from graspgrid.io.chunkio import read_chunk
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.pipeline import ChunkProcessor
    from graspgrid.simulation import GraspSimulator, SimulationSpec

    t0 = time.perf_counter()
    obj = resolve_object("builtin:box")
    spec = GridSpec(step=STEP, so3_level=LEVEL, chunk_size=CHUNK_SIZE)
    plan = GridPlan.build(obj.bounds, spec)
    proc = ChunkProcessor(obj, spec)  # filter only: the chunk's feasible poses go to the file
    summary = proc.process(CHUNK, out)
    proc.close()
    table, meta = read_chunk(summary.path)
    assert meta.object_id == obj.object_id and table.num_rows == summary.counts["feasible"] > 0, summary
    t1 = time.perf_counter()
    pick = np.linspace(0, table.num_rows - 1, min(SIMULATE, table.num_rows)).round().astype(int)  # spread over the chunk
    cols = lambda names: np.stack([table.column(c).to_numpy() for c in names], axis=1)[pick]  # noqa: E731
    T = poses_to_matrices(cols(("position_x", "position_y", "position_z")), cols(("quat_w", "quat_x", "quat_y", "quat_z")))
    sim = GraspSimulator(obj, SimulationSpec())
    try:
        res = sim.simulate(T)
    finally:
        sim.close()
    assert len(res) == len(T), (len(res), len(T))
    t2 = time.perf_counter()
    return {
        "grid_poses": plan.total,
        "chunks": plan.num_chunks,
        "chunk": CHUNK,
        "chunk_poses": summary.poses,
        "counts": summary.counts,
        "rows_written": table.num_rows,
        "simulated": len(res),
        "succeeded": int(res.succeeded),
        "grid_filter_s": round(t1 - t0, 2),
        "simulate_s": round(t2 - t1, 2),
    }


def check_console_script() -> str:
    """The `graspgrid` script is installed with the core (cli/ is in the wheel) but needs the [service] extra:
    it must say so in one line and exit 2, not end in a ModuleNotFoundError traceback."""
    script = os.path.join(os.path.dirname(sys.executable), "graspgrid")
    proc = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, f"graspgrid --help without the extra: exit {proc.returncode}: {proc.stderr[-2000:]}"
    assert "[service]" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return proc.stderr.strip()


def main() -> int:
    t0 = time.perf_counter()
    check_not_core()
    script_says = check_console_script()
    modules = check_imports()
    check_not_core()
    with tempfile.TemporaryDirectory(prefix="graspgrid-core-smoke-") as d:
        os.environ["GRASPGRID_CACHE_DIR"] = os.path.join(d, "cache")  # CoACD decomposes the box afresh
        result = grid_filter_simulate(os.path.join(d, "out"))
    check_not_core()
    print(f"core smoke: {modules} graspgrid modules imported; none of {', '.join(NOT_CORE)} installed or imported")
    print(f"core smoke: the graspgrid script without the extra: {script_says}")
    for k, v in result.items():
        print(f"  {k}: {v}")
    print(f"core smoke: ok in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
