"""Finding 7: a REST job without ``grid`` meant the paper's 5 mm / L = 3 grid (10^9 poses on the YCB mug,
~65 CPU-hours) and started without a word.

Now an omitted grid is ``graspgrid run``'s coarse one (2 cm / L = 1); a grid over GRASPGRID_CONFIRM_POSES
(this controller: 200,000) is 422 with its size unless the request says ``"confirm": true``; and
``POST /v1/plans`` tells the size of any job without starting it.
"""

from __future__ import annotations

import pytest
import trimesh

from graspgrid.geometry.grid import GridPlan, GridSpec

from .conftest import CONFIRM_POSES

pytestmark = pytest.mark.cluster

BOX = trimesh.creation.box(extents=(0.05, 0.05, 0.10)).bounds


def test_an_omitted_grid_is_the_coarse_one(api, box_id):
    r = api.post("/v1/jobs", json={"object_id": box_id, "simulate": False})
    assert r.status_code == 201, r.text
    job = r.json()
    api.post(f"/v1/jobs/{job['job_id']}/cancel")
    assert job["spec"]["grid"]["step"] == 0.02 and job["spec"]["grid"]["so3_level"] == 1
    assert job["poses"]["total"] == GridPlan.build(BOX, GridSpec(step=0.02, so3_level=1)).total == 125_440


def test_a_large_grid_needs_confirm(api, box_id):
    body = {"object_id": box_id, "grid": {"step": 0.01, "so3_level": 2}, "simulate": False, "chunk_size": 1 << 16}
    exact = GridPlan.build(BOX, GridSpec(step=0.01, so3_level=2, chunk_size=1 << 16))
    assert exact.total > CONFIRM_POSES

    jobs_before = [j["job_id"] for j in api.get("/v1/jobs", params={"limit": 500}).json()["jobs"]]
    plan = api.post("/v1/plans", json=body)
    assert plan.status_code == 200, plan.text
    p = plan.json()
    assert (p["poses"], p["chunks"], p["confirm_required"]) == (exact.total, exact.num_chunks, True)
    assert [j["job_id"] for j in api.get("/v1/jobs", params={"limit": 500}).json()["jobs"]] == jobs_before  # nothing queued

    refused = api.post("/v1/jobs", json=body)
    assert refused.status_code == 422, refused.text
    d = refused.json()
    assert d["poses"] == exact.total and "confirm" in d["detail"] and "GRASPGRID_CONFIRM_POSES" in d["detail"]

    ok = api.post("/v1/jobs", json={**body, "confirm": True})
    assert ok.status_code == 201, ok.text
    api.post(f"/v1/jobs/{ok.json()['job_id']}/cancel")
    assert ok.json()["poses"]["total"] == exact.total


def test_a_small_grid_needs_no_confirm(api, box_id):
    p = api.post("/v1/plans", json={"object_id": box_id, "grid": {"step": 0.04, "so3_level": 0}}).json()
    assert p["confirm_required"] is False and p["poses"] == GridPlan.build(BOX, GridSpec(step=0.04, so3_level=0)).total


def test_plans_of_unknown_objects_are_404(api):
    r = api.post("/v1/plans", json={"object_id": "0" * 16})
    assert r.status_code == 404 and "unknown object" in r.text
