"""Latency of the controller's status routes under many pollers, while a job runs.

Builds a ledger of ``--jobs`` finished grid jobs (through the ledger API: each planned,
its chunks claimed and committed with realistic manifests, some with a retried chunk
and one in twenty failed), starts a real controller (``python -m service``, uvicorn on
127.0.0.1, an embedded loopback Ray of two workers) on it, submits one real filter job
of the builtin box over HTTP, and then runs ``--pollers`` concurrent pollers (asyncio +
httpx, one connection each) for ``--seconds``: each alternates ``GET /v1/jobs`` (the
default page) and ``GET /v1/jobs/{id}`` (a random job, or the running one), waiting
``--interval`` seconds between requests, as a client polling a job does.

Loopback only; bounded in time (``--seconds`` at most 60, the start-up at most 120 s)
and stops by itself; the controller is stopped by its pid. Measuring starts once the live
job has committed its first chunk (Ray's workers are up). Prints a human summary, then
as its last line one JSON object with p50/p99 latencies [ms] of both routes and whether
p99 meets the goal (< 100 ms on the default page).

    .venv/bin/python bench/api_load.py [--jobs 1000] [--pollers 50] [--seconds 15] [--interval 0.2]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from graspgrid.geometry.grid import GridPlan, GridSpec  # noqa: E402
from graspgrid.io.results_store import ChunkManifest, ResultsStore, StoredChunk  # noqa: E402
from graspgrid.job_spec import GridJobSpec  # noqa: E402
from graspgrid.objects.catalog import resolve_object  # noqa: E402
from scheduler.jobs import register_object  # noqa: E402
from scheduler.ledger import Ledger  # noqa: E402

TOKEN = "bench-token-0123456789abcdef"
GOAL_P99_MS = 100.0
HISTORY_GRID = GridSpec(step=0.02, so3_level=0, chunk_size=1024)  # 15 chunks per finished job
RUNNING_GRID = {"step": 0.01, "so3_level": 1}  # the live job: long enough to outlast the measurement


def fill_ledger(path: Path, store: ResultsStore, n_jobs: int) -> str:
    """``n_jobs`` finished grid jobs of the builtin box; returns the object id."""
    obj = resolve_object("builtin:box")
    ledger = Ledger(str(path))
    ledger._db.execute("PRAGMA synchronous=OFF")  # set-up only: the controller reopens it with FULL
    try:
        register_object(ledger, store, obj)
        plan = GridPlan.build(obj.bounds, HISTORY_GRID)
        spec = GridJobSpec(obj.object_id, HISTORY_GRID).to_dict()
        rng = random.Random(0)
        for i in range(n_jobs):
            job, _ = ledger.create_job(
                object_id=obj.object_id,
                spec=spec,
                grid_hash=HISTORY_GRID.content_hash(),
                num_chunks=plan.num_chunks,
                total_poses=plan.total,
            )
            claimed = ledger.claim(plan.num_chunks)
            for _, k, _ in claimed:
                poses = min(HISTORY_GRID.chunk_size, plan.total - k * HISTORY_GRID.chunk_size)
                if i % 20 == 7 and k == 3:
                    ledger.fail_chunk(job.job_id, k, "ChunkFileError: chunk 3 unreadable", retry=False, max_submissions=3)
                    continue
                if rng.random() < 0.05:  # a retried chunk: an error recorded, then committed on its second attempt
                    ledger.fail_chunk(job.job_id, k, "StoreUnavailableError: timed out", retry=True, max_submissions=3)
                    ledger.claim(1)
                feasible = rng.randrange(0, poses // 4)
                relpath = f"object_id={obj.object_id}/grid_hash=g/chunk-{k:08d}.parquet"
                stored = StoredChunk(relpath, f"{rng.getrandbits(256):064x}", 40_000 + feasible * 60)
                counts = {"feasible": feasible, "empty": poses // 2, "collision": poses - poses // 2 - feasible}
                m = ChunkManifest.of(k, stored, rows=feasible, poses=poses, counts=counts, attempt=1, seconds=0.5)
                ledger.commit_chunk(job.job_id, k, m.to_dict())
        for job_id in ledger.unpublished(limit=n_jobs):
            ledger.mark_published(job_id)
    finally:
        ledger.close()
    return obj.object_id


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_controller(tmp: Path, ledger: Path, store: Path) -> tuple[subprocess.Popen, str]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRASPGRID_") and k != "RAY_ADDRESS"}
    env.update(
        GRASPGRID_TOKEN=TOKEN,
        GRASPGRID_LEDGER=str(ledger),
        GRASPGRID_STORE=str(store),
        GRASPGRID_HOST="127.0.0.1",
        GRASPGRID_PORT=str(port),
        GRASPGRID_LOCAL_WORKERS="2",
        GRASPGRID_MAX_IN_FLIGHT="4",
        RAY_memory_monitor_refresh_ms="0",
    )
    log = open(tmp / "controller.log", "wb")  # noqa: SIM115 - the controller writes to it for its lifetime
    proc = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    return proc, f"http://127.0.0.1:{port}"


def wait_ready(url: str, proc: subprocess.Popen, timeout: float = 120) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the controller exited with {proc.returncode}")
        try:
            if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise TimeoutError(f"{url} not ready after {timeout} s")


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)


async def poll(url: str, job_ids: list[str], live: str, pollers: int, seconds: float, interval: float) -> dict:
    import httpx

    lat: dict[str, list[float]] = {"list": [], "get": []}
    errors = 0
    deadline = time.monotonic() + seconds

    async def poller(i: int) -> None:
        nonlocal errors
        rng = random.Random(i)
        headers = {"Authorization": f"Bearer {TOKEN}"}
        async with httpx.AsyncClient(base_url=url, headers=headers, timeout=30, limits=httpx.Limits(max_connections=1)) as c:
            await asyncio.sleep(rng.uniform(0, interval))  # spread the pollers' phases
            turn = i % 2
            while time.monotonic() < deadline:
                what = "list" if turn == 0 else "get"
                path = "/v1/jobs" if what == "list" else f"/v1/jobs/{live if rng.random() < 0.2 else rng.choice(job_ids)}"
                t0 = time.perf_counter()
                r = await c.get(path)
                dt = time.perf_counter() - t0
                if r.status_code != 200:
                    errors += 1
                else:
                    lat[what].append(dt * 1000)
                turn ^= 1
                await asyncio.sleep(interval)

    await asyncio.gather(*(poller(i) for i in range(pollers)))
    return {"lat": lat, "errors": errors}


def pct(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    s = sorted(xs)
    return round(s[min(len(s) - 1, int(q * len(s)))], 2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=1000, help="finished jobs in the ledger")
    ap.add_argument("--pollers", type=int, default=50, help="concurrent pollers")
    ap.add_argument("--seconds", type=float, default=15.0, help="measurement time (at most 60)")
    ap.add_argument("--interval", type=float, default=0.2, help="each poller's pause between requests [s]")
    args = ap.parse_args(argv)
    seconds = min(max(args.seconds, 1.0), 60.0)
    import httpx

    with tempfile.TemporaryDirectory(prefix="graspgrid-api-load-") as d:
        tmp = Path(d)
        ledger_path, store_path = tmp / "ledger.sqlite", tmp / "store"
        t0 = time.perf_counter()
        oid = fill_ledger(ledger_path, ResultsStore(str(store_path)), args.jobs)
        fill_s = time.perf_counter() - t0
        reader = Ledger(str(ledger_path))
        job_ids = [r[0] for r in reader._db.execute("SELECT job_id FROM jobs")]
        reader.close()
        proc, url = start_controller(tmp, ledger_path, store_path)
        try:
            wait_ready(url, proc)
            with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60) as c:
                r = c.post("/v1/jobs", json={"object_id": oid, "grid": RUNNING_GRID, "chunk_size": 256, "simulate": False})
                r.raise_for_status()
                live = r.json()["job_id"]
                deadline = time.monotonic() + 120  # measure while it runs: once its first chunk committed
                while c.get(f"/v1/jobs/{live}").json()["chunks"]["done"] == 0 and time.monotonic() < deadline:
                    time.sleep(0.5)
                res = asyncio.run(poll(url, job_ids, live, args.pollers, seconds, args.interval))
                j = c.get(f"/v1/jobs/{live}").json()
                page = len(c.get("/v1/jobs").json()["jobs"])
                c.post(f"/v1/jobs/{live}/cancel")
        finally:
            stop(proc)
    lat = res["lat"]
    out = {
        "bench": "api_load",
        "jobs": args.jobs + 1,
        "pollers": args.pollers,
        "seconds": seconds,
        "interval_s": args.interval,
        "page": page,
        "list_requests": len(lat["list"]),
        "get_requests": len(lat["get"]),
        "errors": res["errors"],
        "list_p50_ms": pct(lat["list"], 0.5),
        "list_p99_ms": pct(lat["list"], 0.99),
        "get_p50_ms": pct(lat["get"], 0.5),
        "get_p99_ms": pct(lat["get"], 0.99),
        "requests_per_s": round((len(lat["list"]) + len(lat["get"])) / seconds, 1),
        "live_job": {"state": j["state"], "chunks_done": j["chunks"]["done"], "chunks_total": j["chunks"]["total"]},
        "fill_seconds": round(fill_s, 1),
        "cpu_count": os.cpu_count(),
        "load_avg_1m": round(os.getloadavg()[0], 2),
        "goal_p99_ms": GOAL_P99_MS,
    }
    out["meets_goal"] = bool(
        out["list_p99_ms"] is not None
        and out["get_p99_ms"] is not None
        and max(out["list_p99_ms"], out["get_p99_ms"]) < GOAL_P99_MS
        and not res["errors"]
    )
    print(
        f"{args.pollers} pollers, {out['requests_per_s']} req/s over {seconds:g} s on {args.jobs + 1} jobs: "
        f"GET /v1/jobs p50 {out['list_p50_ms']} ms, p99 {out['list_p99_ms']} ms; GET /v1/jobs/{{id}} p50 "
        f"{out['get_p50_ms']} ms, p99 {out['get_p99_ms']} ms; live job {out['live_job']}"
    )
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
