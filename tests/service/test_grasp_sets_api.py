"""Grasp sets and benchmarks over HTTP: a live uvicorn controller on the loopback Ray cluster.

Upload a reference's own successes (Parquet, raw body) and random poses (npy, multipart), score both with
``POST /v1/benchmarks``, follow progress at ``/v1/jobs/{id}``, read score.json; bad uploads are 422 naming
the field and row (nothing stored), oversized ones 413, another gripper's set 422.
"""

from __future__ import annotations

import io
import os
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.simulation.spec import SimulationSpec
from tests.ray_helpers import ControllerProcess
from tests.service.test_api import box_ply

pytestmark = pytest.mark.cluster
MAX_BYTES = 200_000


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gsapi")
    env = {"GRASPGRID_MAX_GRASP_SET_BYTES": str(MAX_BYTES), "GRASPGRID_MAX_GRASP_SET_GRASPS": "1000"}
    c = ControllerProcess(tmp, ray_cluster.address, extra_env=env).start()
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(controller):
    with controller.client() as client:
        yield client


def _wait(api, path, timeout=300):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        j = api.get(path).json()
        if j["state"] not in ("queued", "running"):
            return j
        time.sleep(0.3)
    raise TimeoutError(path)


@pytest.fixture(scope="module")
def reference(api):
    r = api.post("/v1/objects", params={"format": "ply", "name": "box"}, content=box_ply())
    assert r.status_code == 201, r.text
    body = {
        "object_id": r.json()["object_id"],
        "grid": {"step": 0.03, "so3_level": 0},
        "chunk_size": 2048,
        "simulation": SimulationSpec().to_dict(),
    }
    r = api.post("/v1/jobs", json=body)
    assert r.status_code == 201, r.text
    job = _wait(api, f"/v1/jobs/{r.json()['job_id']}")
    assert job["state"] == "succeeded" and job["poses"]["succeeded"] > 0
    tables = [pq.read_table(io.BytesIO(api.get(f"/v1/jobs/{job['job_id']}/chunks/{k}").content)) for k in range(job["chunks"]["total"])]
    t = pa.concat_tables(tables)
    held = np.asarray(t.column("object_in_gripper").to_pylist(), dtype=object) == True  # noqa: E712
    successes = t.filter(pa.array(held))
    assert successes.num_rows == job["poses"]["succeeded"]
    return job, successes


def _benchmark(api, ref_id, gid, **over):
    r = api.post("/v1/benchmarks", json={"reference_job": ref_id, "grasp_set": gid, **over})
    assert r.status_code == 201, r.text
    bid = r.json()["benchmark_id"]
    progress = _wait(api, f"/v1/jobs/{bid}")  # the existing job routes show its progress
    assert progress["state"] == "succeeded", progress
    status = api.get(f"/v1/benchmarks/{bid}").json()
    assert status["state"] == "succeeded" and set(status["links"]) >= {"score", "plot", "missed"}
    return status, api.get(f"/v1/benchmarks/{bid}/score").json()


def test_upload_and_score_the_references_successes_and_random_poses(api, reference):
    job, successes = reference
    cols = ["position_x", "position_y", "position_z", "quat_w", "quat_x", "quat_y", "quat_z"]
    sink = io.BytesIO()
    pq.write_table(successes.select(cols), sink)
    r = api.post("/v1/grasp-sets", params={"format": "parquet", "name": "own"}, content=sink.getvalue())
    assert r.status_code == 201, r.text
    own = r.json()
    assert own["grasps"] == successes.num_rows and own["format"] == "parquet" and own["gripper"] == "franka_panda"
    again = api.post("/v1/grasp-sets", params={"format": "parquet", "name": "own"}, content=sink.getvalue())
    assert again.status_code == 200 and again.json()["id"] == own["id"]  # content-addressed: stored once
    assert api.get(f"/v1/grasp-sets/{own['id']}").json() == own

    rng = np.random.default_rng(3)
    q = rng.normal(size=(150, 4))
    T = poses_to_matrices(rng.uniform(-0.15, 0.15, size=(150, 3)), q / np.linalg.norm(q, axis=1, keepdims=True))
    buf = io.BytesIO()
    np.save(buf, T)
    r = api.post("/v1/grasp-sets", files={"file": ("random.npy", buf.getvalue())}, data={"name": "random"})
    assert r.status_code == 201, r.text
    rand = r.json()
    assert rand["format"] == "npy" and rand["grasps"] == 150 and rand["name"] == "random"
    listed = api.get("/v1/grasp-sets", params={"limit": 10}).json()
    assert listed["total"] == 2 and [s["id"] for s in listed["grasp_sets"]] == [rand["id"], own["id"]]

    status, score = _benchmark(api, job["job_id"], own["id"], chunk_samples=32, robust={"eps": 0.5, "gamma": 0.05})
    assert score["precision"] == 1.0 and set(score["cov1"].values()) == {1.0} and score["feasible_share"] == 1.0
    assert status["grasps"]["succeeded"] == own["grasps"] and status["result"]["precision"] == 1.0
    _status, score = _benchmark(api, job["job_id"], rand["id"], eps=["20mm", 0.5])
    assert score["precision"] <= 0.05 and score["feasible"] < 15 and len(score["eps"]) == 2
    assert api.get(f"/v1/benchmarks/{_status['benchmark_id']}/plot").content[:4] == b"\x89PNG"
    bid = _status["benchmark_id"]
    assert api.get(f"/v1/jobs/{bid}/export", params={"format": "npz"}).status_code == 404  # not a grid job's chunks
    assert api.get(f"/v1/jobs/{bid}/grasps").status_code == 404  # a benchmark's grasps: /v1/benchmarks/{id}/grasps
    assert api.get(f"/v1/benchmarks/{bid}/grasps", params={"which": "grasps"}).json()["total"] == 150
    mine = api.get("/v1/benchmarks", params={"reference_job": job["job_id"]}).json()["benchmarks"]
    assert {b["grasp_set"] for b in mine} == {own["id"], rand["id"]}


def test_a_benchmarks_final_chunk_is_not_a_parquet_chunk(api, reference):
    """GET /v1/jobs/{benchmark}/chunks/{last}: the scoring chunk stores score.json, not Parquet: 404 naming /score."""
    job, successes = reference
    cols = ["position_x", "position_y", "position_z", "quat_w", "quat_x", "quat_y", "quat_z"]
    sink = io.BytesIO()
    pq.write_table(successes.select(cols).slice(0, 5), sink)
    r = api.post("/v1/grasp-sets", params={"format": "parquet", "name": "five"}, content=sink.getvalue())
    assert r.status_code in (200, 201), r.text
    status, score = _benchmark(api, job["job_id"], r.json()["id"], chunk_samples=4)
    bid, total = status["benchmark_id"], api.get(f"/v1/jobs/{status['benchmark_id']}").json()["chunks"]["total"]
    assert total == 3  # two chunks of <= 4 grasps, then the scoring chunk
    first = api.get(f"/v1/jobs/{bid}/chunks/0")
    assert first.status_code == 200 and pq.read_table(io.BytesIO(first.content)).num_rows == 4
    last = api.get(f"/v1/jobs/{bid}/chunks/{total - 1}")
    assert last.status_code == 404 and f"/v1/benchmarks/{bid}/score" in last.json()["detail"], last.text
    assert api.get(f"/v1/benchmarks/{bid}/score").json()["grasps"] == score["grasps"] == 5


def test_bad_uploads_and_benchmarks(api, reference):
    job, _ = reference
    before = api.get("/v1/grasp-sets").json()["total"]
    T = np.tile(np.eye(4), (5, 1, 1))
    T[3, 0, 0] = 2.0  # row 3 is not a rotation
    buf = io.BytesIO()
    np.save(buf, T)
    r = api.post("/v1/grasp-sets", params={"format": "npy"}, content=buf.getvalue())
    assert r.status_code == 422 and r.json()["row"] == 3 and r.json()["field"], r.text
    r = api.post("/v1/grasp-sets", content=b"not a grasp file")
    assert r.status_code == 422 and r.json()["field"] == "format", r.text
    big = io.BytesIO()
    np.save(big, np.tile(np.eye(4), (2000, 1, 1)))  # 256 kB > the 200 kB limit
    r = api.post("/v1/grasp-sets", params={"format": "npy"}, content=big.getvalue())
    assert r.status_code == 413 and "GRASPGRID_MAX_GRASP_SET_BYTES" in r.text
    many = io.BytesIO()
    np.save(many, np.tile(np.eye(4), (1500, 1, 1)))  # 192 kB: under the byte limit, over GRASPGRID_MAX_GRASP_SET_GRASPS = 1000
    r = api.post("/v1/grasp-sets", params={"format": "npy"}, content=many.getvalue())
    assert r.status_code == 422 and "1,000" in r.json()["detail"], r.text
    assert api.get("/v1/grasp-sets").json()["total"] == before  # nothing stored

    ok = io.BytesIO()
    np.save(ok, np.tile(np.eye(4), (3, 1, 1)))
    r = api.post("/v1/grasp-sets", params={"format": "npy", "gripper": "robotiq_2f85"}, content=ok.getvalue())
    assert r.status_code == 201, r.text
    r = api.post("/v1/benchmarks", json={"reference_job": job["job_id"], "grasp_set": r.json()["id"]})
    assert r.status_code == 422 and "gripper" in r.text
    r = api.post("/v1/benchmarks", json={"reference_job": job["job_id"], "grasp_set": "0" * 16})
    assert r.status_code == 404 and "grasp set" in r.text
    r = api.post("/v1/benchmarks", json={"reference_job": "0" * 32, "grasp_set": "0" * 16})
    assert r.status_code == 404 and "reference job" in r.text
    assert api.get(f"/v1/grasp-sets/{'f' * 16}").status_code == 404


def test_benchmark_page_uploads_scores_and_shows_the_table(controller, api, reference, tmp_path):
    """The dashboard's benchmark page in headless Chromium at 1400 px: upload a set, see it scored beside the others."""
    from tests.browser_helpers import launched_browser, require_chromium
    from tests.ray_helpers import TOKEN

    require_chromium()
    job, successes = reference
    p, q = (
        np.column_stack([successes.column(c).to_numpy() for c in cols])
        for cols in (["position_x", "position_y", "position_z"], ["quat_w", "quat_x", "quat_y", "quat_z"])
    )
    f = tmp_path / "first20.npy"
    np.save(f, poses_to_matrices(p[:20], q[:20]))
    problems: list[str] = []
    with launched_browser() as browser:
        page = browser.new_context(viewport={"width": 1400, "height": 1000}).new_page()
        page.on("pageerror", lambda e: problems.append(f"pageerror: {e}"))
        page.on("response", lambda r: r.status >= 400 and problems.append(f"HTTP {r.status} {r.url}"))
        page.goto(controller.url + "/ui/index.html")
        page.evaluate(f"sessionStorage.setItem('graspgrid.token', {TOKEN!r})")
        page.goto(f"{controller.url}/ui/benchmark.html?reference={job['job_id']}")
        page.set_input_files("#gs-file", str(f))
        page.fill("#gs-name", "first-20")
        page.click("#grasp-set-form button[type=submit]")
        rows = page.locator("[data-testid=benchmark-row]")
        deadline = time.monotonic() + 300
        while not (rows.filter(has_text="first-20").count() and "succeeded" in rows.filter(has_text="first-20").inner_text()):
            assert time.monotonic() < deadline, page.inner_text("main")
            time.sleep(0.5)
        row = rows.filter(has_text="first-20")
        assert row.locator("[data-testid=precision]").inner_text() == "1.000"
        assert rows.count() >= 3  # the two sets scored over REST above, and this one
        deadline = time.monotonic() + 60
        while page.locator("[data-testid=benchmark-plot] img").count() < 3:
            assert time.monotonic() < deadline, "the coverage plots did not load"
            time.sleep(0.5)
        # 3D: the random set's missed reference grasps (20, missed_k), then its own 150 grasps
        random_id = page.locator("#bench-3d option", has_text="random").get_attribute("value")
        page.select_option("#bench-3d", value=random_id)

        def total() -> str:
            t = page.locator("[data-testid=grasp-total]")
            return t.inner_text() if t.count() else ""

        deadline = time.monotonic() + 60
        while total() != "20":
            assert time.monotonic() < deadline, page.inner_text("main")
            time.sleep(0.3)
        page.check("#opt-grasps")
        while total() != "150":
            assert time.monotonic() < deadline, page.inner_text("main")
            time.sleep(0.3)
        width = page.evaluate("[document.documentElement.scrollWidth, document.documentElement.clientWidth]")
        assert width[0] <= width[1], f"the page is {width[0]} px wide in a {width[1]} px viewport"
        shots = os.environ.get("GRASPGRID_SCREENSHOTS")  # e.g. docs/screenshots: keep the page's picture
        page.screenshot(path=str(Path(shots) / "benchmark.png" if shots else tmp_path / "benchmark.png"), full_page=True)
    assert not problems, problems
