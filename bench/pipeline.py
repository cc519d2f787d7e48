"""End-to-end throughput of the distributed pipeline vs the same work in-process.

Runs one job (built-in box, a coarse grid; simulated in MuJoCo when graspgrid.simulation
is available, else filter-only) twice in the same run:

* in-process: one ChunkProcessor in this process over every chunk (object load,
  collision model and MuJoCo model build included), writing chunk files locally;
* cluster: through the real scheduler (ledger, dispatch loop, Ray tasks, results store)
  on a local two-node Ray cluster on loopback (both nodes on 127.0.0.1, one CPU each),
  from submission until the job's manifest is written; cluster start-up excluded.

Prints a human summary, then as its last line one JSON object: ``cluster`` and
``in_process`` rates (simulated grasps/s, or poses/s filter-only), ``speedup`` and
``overhead`` = 1 - cluster / (workers * in_process): the share of ideal linear scaling
lost (goal <= 0.10). ``in_process_parallel`` runs the same chunks in ``workers`` plain OS
processes (no Ray, ledger or store) and ``overhead_vs_parallel`` = 1 - cluster / that: the
cost of the distribution itself at equal parallelism, which contention cannot inflate. On a shared or small machine the workers compete for cores with
each other and with everything else, which shows up here too (``cpu_count`` and the
load average are reported). ``store_share`` is the part of the workers' task time spent
handing the chunk file to the results store: the distribution's own cost per chunk.

    .venv/bin/python bench/pipeline.py [--step 0.02] [--level 1] [--chunk-size 4096] [--no-sim]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from graspgrid.geometry.grid import GridSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.pipeline import ChunkProcessor
from graspgrid.simulation.spec import build_sim_spec


def in_process(spec: GridSpec, sim: dict | None, out: Path, part: int = 0, parts: int = 1) -> dict:
    """Process chunks ``part, part + parts, ...`` of the job in this process (all of them by default)."""
    t0 = time.perf_counter()
    obj = resolve_object("builtin:box")
    proc = ChunkProcessor(obj, spec, sim_spec=build_sim_spec(sim))
    poses = simulated = feasible = 0
    for k in range(part, proc.plan.num_chunks, parts):
        s = proc.process(k, out)
        poses += s.poses
        feasible += s.counts["feasible"]
        simulated += s.simulated
    return {"seconds": time.perf_counter() - t0, "poses": poses, "feasible": feasible, "simulated": simulated}


def in_process_parallel(spec: GridSpec, sim: dict | None, out: Path, workers: int) -> dict:
    """The same work split over ``workers`` plain OS processes (no Ray, no ledger, no store): the
    parallel baseline that isolates the distribution's own overhead from the cores' contention."""
    from concurrent.futures import ProcessPoolExecutor

    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        parts = list(pool.map(in_process, [spec] * workers, [sim] * workers, [out] * workers, range(workers), [workers] * workers))
    total = {k: sum(p[k] for p in parts) for k in ("poses", "feasible", "simulated")}
    return {"seconds": time.perf_counter() - t0, **total}


def on_cluster(spec: GridSpec, sim: dict | None, root: Path) -> dict:
    import ray
    from ray.cluster_utils import Cluster

    from graspgrid.io.results_store import ResultsStore
    from graspgrid.job_spec import GridJobSpec
    from scheduler.dispatch import Scheduler
    from scheduler.jobs import register_object, submit_job
    from scheduler.ledger import Ledger
    from scheduler.raycluster import LOOPBACK, loopback_only

    os.environ.setdefault("RAY_memory_monitor_refresh_ms", "0")
    loopback_only()  # every Ray port on 127.0.0.1
    cluster = Cluster(
        initialize_head=True, enable_token_auth=False, head_node_args=dict(num_cpus=1, node_ip_address=LOOPBACK, include_dashboard=False)
    )
    try:
        cluster.add_node(num_cpus=1, node_ip_address=LOOPBACK)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, log_to_driver=False)
        ledger = Ledger(str(root / "ledger.sqlite"))
        store = ResultsStore(root / "store")
        sched = Scheduler(ledger, store, max_in_flight=4).start()
        t0 = time.perf_counter()
        obj = resolve_object("builtin:box")
        register_object(ledger, store, obj)
        job, _ = submit_job(ledger, GridJobSpec(obj.object_id, spec, build_sim_spec(sim)))
        sched.wake()
        j = sched.wait_job(job.job_id, timeout=1800, poll_s=0.02)
        wall = time.perf_counter() - t0
        sched.stop()
        assert j.state == "succeeded", j
        ms = ledger.committed(job.job_id)
        task_s = sum(m["seconds"] for m in ms)
        return {
            "store_share": sum(m["store_seconds"] for m in ms) / task_s,
            "task_seconds": task_s,
            "seconds": wall,
            "poses": j.poses_done,
            "feasible": j.feasible,
            "simulated": j.simulated,
            "workers": int(ray.cluster_resources().get("CPU", 0)),
        }
    finally:
        ray.shutdown()
        cluster.shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--step", type=float, default=0.02, help="lattice step [m]")
    ap.add_argument("--level", type=int, default=1, help="SO(3) level")
    ap.add_argument("--chunk-size", type=int, default=4096)
    ap.add_argument("--no-sim", action="store_true", help="filter only, even if the simulation is available")
    args = ap.parse_args(argv)
    simulate = not args.no_sim and importlib.util.find_spec("graspgrid.simulation") is not None
    sim = None
    if simulate:
        from graspgrid.simulation.spec import SimulationSpec

        sim = SimulationSpec().to_dict()
    spec = GridSpec(step=args.step, so3_level=args.level, chunk_size=args.chunk_size)
    with tempfile.TemporaryDirectory(prefix="graspgrid-bench-") as tmp:
        a = in_process(spec, sim, Path(tmp) / "local")
        b = on_cluster(spec, sim, Path(tmp))
        c = in_process_parallel(spec, sim, Path(tmp) / "parallel", b["workers"])
    for x in (b, c):
        assert (a["poses"], a["feasible"], a["simulated"]) == (x["poses"], x["feasible"], x["simulated"]), (a, x)
    unit = "simulated_grasps" if simulate else "poses"
    n = a["simulated"] if simulate else a["poses"]
    r_in, r_cl, r_par = n / a["seconds"], n / b["seconds"], n / c["seconds"]
    workers = b["workers"]
    result = {
        "metric": f"{unit}_per_s",
        "simulated": simulate,
        "cluster": round(r_cl, 2),
        "in_process": round(r_in, 2),
        "workers": workers,
        "speedup": round(r_cl / r_in, 3),
        "overhead": round(1 - r_cl / (workers * r_in), 3),
        "in_process_parallel": round(r_par, 2),
        "overhead_vs_parallel": round(1 - r_cl / r_par, 3),
        "store_share": round(b["store_share"], 4),
        "worker_task_seconds": round(b["task_seconds"], 3),
        "cluster_seconds": round(b["seconds"], 3),
        "in_process_seconds": round(a["seconds"], 3),
        "poses": a["poses"],
        "feasible": a["feasible"],
        "grid": {"step": args.step, "so3_level": args.level, "chunk_size": args.chunk_size},
        "cpu_count": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    print(
        f"{unit}: in-process {r_in:,.1f}/s ({a['seconds']:.1f} s), two-node cluster {r_cl:,.1f}/s "
        f"({b['seconds']:.1f} s), speedup x{r_cl / r_in:.2f} on {workers} workers"
    )
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
