"""Operator limits and liveness over HTTP, on a real uvicorn controller with small limits.

CPU-heavy uploads run off the event loop (health checks and reads answer while one is
processed) under a bound of CPU slots (429 beyond it); a grid over the pose limit is 422
and a submission over the active-job limit 429, each naming the setting that raises it;
a second controller on the same ledger refuses to start, naming the owner's pid.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest
import trimesh

from tests.ray_helpers import PROJECT_ROOT, TINY, ControllerProcess

from .test_api import box_ply

pytestmark = pytest.mark.cluster


@pytest.fixture(scope="module")
def limited(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("limits")
    c = ControllerProcess(
        tmp,
        ray_cluster.address,
        extra_env={
            "GRASPGRID_MAX_CPU_REQUESTS": "1",
            "GRASPGRID_CPU_WAIT_S": "0",
            "GRASPGRID_MAX_ACTIVE_JOBS": "2",
            "GRASPGRID_CONFIRM_CPU_HOURS": "1e-7",  # every estimated job is "large": held to its estimate below
        },
    ).start()
    c.tmp = tmp
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(limited):
    with limited.client() as client:
        yield client


@pytest.fixture(scope="module")
def box_id(api):
    r = api.post("/v1/objects", params={"format": "ply", "name": "box"}, content=box_ply())
    assert r.status_code == 201, r.text
    return r.json()["object_id"]


def _filter_job(object_id, **over):
    return {
        "object_id": object_id,
        "grid": {"step": TINY["step"], "so3_level": TINY["so3_level"]},
        "chunk_size": 8,
        "simulate": False,
        **over,
    }


def test_health_and_reads_answer_while_a_slow_upload_is_processed(api, limited, box_id):
    # a 327,680-triangle sphere (6 MB of PLY): seconds of parsing, validation and mass properties
    sphere = trimesh.exchange.ply.export_ply(trimesh.creation.icosphere(subdivisions=7, radius=0.04), encoding="binary")
    done, result = threading.Event(), {}

    def upload():
        with limited.client() as c:
            while True:  # a box upload may hold the one slot when the sphere arrives: then it is 429, retry
                result["r"] = c.post("/v1/objects", params={"format": "ply", "name": "sphere"}, content=sphere)
                if result["r"].status_code != 429:
                    break
        done.set()

    t = threading.Thread(target=upload)
    t.start()
    try:
        busy = None
        while not done.is_set():  # until a second upload finds the one CPU slot taken by the sphere
            r = api.post("/v1/objects", params={"format": "ply"}, content=box_ply())
            if r.status_code == 429:
                busy = r
                break
            assert r.status_code == 201, r.text
        assert busy is not None, "the sphere finished before a second upload found its slot taken"
        health = api.get("/healthz")
        meta = api.get(f"/v1/objects/{box_id}")
        jobs = api.get("/v1/jobs")
        answered_during_upload = not done.is_set()
    finally:
        t.join(120)
    assert answered_during_upload, "health and reads waited for the upload"
    assert health.status_code == 200 and meta.status_code == 200 and jobs.status_code == 200
    assert busy.headers["retry-after"].isdigit()
    assert "GRASPGRID_MAX_CPU_REQUESTS" in busy.json()["detail"] and "GRASPGRID_CPU_WAIT_S" in busy.json()["detail"]
    assert result["r"].status_code == 201, result["r"].text
    assert result["r"].json()["volume"] == pytest.approx(4 / 3 * 3.14159 * 0.04**3, rel=0.01)


def test_grid_over_the_default_pose_limit_is_422_naming_the_setting(api, box_id):
    r = api.post("/v1/jobs", json=_filter_job(box_id, grid={"step": 0.001, "so3_level": 4}, chunk_size=1 << 17))
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "GRASPGRID_MAX_JOB_POSES" in detail and "20,000,000,000" in detail and "at least" in detail


def test_plan_with_a_budget_estimates_and_a_budget_over_the_setting_is_422(api, box_id):
    body = _filter_job(box_id, grid={"step": 0.04, "so3_level": 1}, chunk_size=4096)
    exact = api.post("/v1/plans", json=body).json()
    assert exact["estimate"] is None
    r = api.post("/v1/plans", params={"budget_s": 1}, json=body)
    assert r.status_code == 200, r.text
    est = r.json()["estimate"]
    assert r.json()["poses"] == exact["poses"] and est["held"] is None  # a filter-only body plans a filter-only job
    assert est["feasible"]["lo95"] <= est["feasible"]["estimate"] <= est["feasible"]["hi95"] <= exact["poses"]
    r = api.post("/v1/plans", params={"budget_s": 31}, json=body)
    assert r.status_code == 422 and "budget_s" in r.json()["detail"] and "GRASPGRID_MAX_PLAN_BUDGET_S" in r.json()["detail"]


def test_a_planned_job_over_the_cpu_hour_threshold_needs_confirm(api, box_id):
    body = _filter_job(box_id, grid={"step": 0.05, "so3_level": 0}, chunk_size=4096)
    r = api.post("/v1/plans", params={"budget_s": 1}, json=body)
    assert r.status_code == 200, r.text
    plan = r.json()
    assert plan["confirm_required"] and plan["poses"] < plan["confirm_poses"]  # by its cost, not its size
    assert plan["estimated_cpu_hours"] > plan["confirm_cpu_hours"] == 1e-7
    refused = api.post("/v1/jobs", json=body)
    assert refused.status_code == 422, refused.text
    assert "GRASPGRID_CONFIRM_CPU_HOURS" in refused.json()["detail"] and refused.json()["estimated_cpu_hours"] > 0
    ids = []
    try:
        ok = api.post("/v1/jobs", json={**body, "confirm": True})
        assert ok.status_code == 201, ok.text
        ids.append(ok.json()["job_id"])
        api.post(f"/v1/jobs/{ids[0]}/cancel")
        # a spec nobody planned is held to its pose count alone
        unplanned = api.post("/v1/jobs", json={**body, "grid": {"step": 0.06, "so3_level": 0}})
        assert unplanned.status_code == 201, unplanned.text
        ids.append(unplanned.json()["job_id"])
    finally:
        for j in ids:
            api.post(f"/v1/jobs/{j}/cancel")


def test_active_job_limit_is_429_naming_the_setting(api, box_id):
    ids = []
    try:
        for _ in range(2):
            r = api.post("/v1/jobs", json=_filter_job(box_id))  # ~1,900 chunks: still running below
            assert r.status_code == 201, r.text
            ids.append(r.json()["job_id"])
        over = api.post("/v1/jobs", json=_filter_job(box_id))
        states = [api.get(f"/v1/jobs/{j}").json()["state"] for j in ids]
        assert states != ["succeeded", "succeeded"]
        assert over.status_code == 429, over.text
        assert over.headers["retry-after"].isdigit() and "GRASPGRID_MAX_ACTIVE_JOBS" in over.json()["detail"]
        api.post(f"/v1/jobs/{ids[0]}/cancel")
        again = api.post("/v1/jobs", json=_filter_job(box_id))  # one slot free again
        assert again.status_code == 201, again.text
        ids.append(again.json()["job_id"])
    finally:
        for j in ids:
            api.post(f"/v1/jobs/{j}/cancel")


def test_a_job_without_simulation_field_simulates_with_the_default_spec(api, box_id):
    from graspgrid.simulation.spec import SimulationSpec

    body = {"object_id": box_id, "grid": {"step": TINY["step"], "so3_level": TINY["so3_level"]}, "chunk_size": 8}
    r = api.post("/v1/jobs", json=body)
    assert r.status_code == 201, r.text
    job_id = r.json()["job_id"]
    api.post(f"/v1/jobs/{job_id}/cancel")  # only the stored spec matters here
    assert api.get(f"/v1/jobs/{job_id}").json()["spec"]["simulation"] == SimulationSpec().to_dict()
    for skip in ({"simulate": False}, {"simulation": None}):
        s = api.post("/v1/jobs", json={**body, **skip})
        assert s.status_code == 201, s.text
        api.post(f"/v1/jobs/{s.json()['job_id']}/cancel")
        assert api.get(f"/v1/jobs/{s.json()['job_id']}").json()["spec"]["simulation"] is None
    both = api.post("/v1/jobs", json={**body, "simulate": False, "simulation": SimulationSpec().to_dict()})
    assert both.status_code == 422 and "simulate is false" in both.text
    schema = api.get("/openapi.json").json()["components"]["schemas"]["JobRequest"]["properties"]
    assert "default SimulationSpec" in schema["simulation"]["description"]


def test_second_controller_on_the_same_ledger_refuses_naming_the_owner(limited):
    env = {**limited.env, "GRASPGRID_PORT": "0"}
    r = subprocess.run([sys.executable, "-m", "cli.main", "serve"], cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    assert f"pid {limited.proc.pid}" in r.stderr and "ledger" in r.stderr
    assert (limited.tmp / "ledger.sqlite.lock").read_text().strip() == str(limited.proc.pid)
    assert os.path.exists(limited.tmp / "ledger.sqlite")
