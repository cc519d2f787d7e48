"""Finding 4: the grid plan was built before the pose limit was checked (a so3_level 6, step 0.001 job got
its 422 after 55-74 s while the controller grew from 1.6 to 10.4 GB), outside the CPU-slot limit, and the
schema allowed L = 7.

Now the pose count is bounded arithmetically before any orientation exists (an L >= 4 job over the limit
is refused at once, the controller's memory unchanged), planning runs under the CPU slots, and the
schema's level bound is the one the service can plan (L <= 4).
"""

from __future__ import annotations

import time

import psutil
import pytest

from graspgrid.geometry.grid import GridPlan, GridSpec, pose_count_bounds
from service.models import MAX_JOB_LEVEL
from tests.ray_helpers import TOKEN, ControllerProcess

from .conftest import box_ply

pytestmark = pytest.mark.cluster


def _rss(pid: int) -> int:
    return psutil.Process(pid).memory_info().rss


@pytest.mark.parametrize("level,step", [(4, 0.001), (4, 0.0015)])
def test_over_the_limit_is_refused_before_any_plan(api, controller, box_id, level, step):
    before = _rss(controller.proc.pid)
    t0 = time.perf_counter()
    r = api.post("/v1/jobs", json={"object_id": box_id, "grid": {"step": step, "so3_level": level}, "simulate": False})
    seconds = time.perf_counter() - t0
    grown = _rss(controller.proc.pid) - before
    print(f"\nL = {level}, step {step}: {r.status_code} in {seconds * 1e3:.1f} ms, controller RSS +{grown / 2**20:.1f} MB")
    assert r.status_code == 422, r.text
    assert "at least" in r.json()["detail"] and "GRASPGRID_MAX_JOB_POSES" in r.json()["detail"]
    assert grown < 50 * 2**20  # the L = 4 plan alone would be ~300 MB of temporaries
    # Not a timing test: the old path needed seconds at L = 4 (minutes at L = 6); this bound only tells
    # "no plan was built" from "a plan was built" on any machine.
    assert seconds < 2.0


def test_the_level_bound_is_what_the_service_can_plan(api, box_id):
    assert MAX_JOB_LEVEL == 4
    for level in (5, 6, 7):
        r = api.post("/v1/jobs", json={"object_id": box_id, "grid": {"step": 0.1, "so3_level": level}, "simulate": False})
        assert r.status_code == 422 and "so3_level" in r.text, r.text
    schema = api.get("/openapi.json").json()["components"]["schemas"]["GridRequest"]["properties"]["so3_level"]
    assert schema["maximum"] == MAX_JOB_LEVEL


def test_bounds_bracket_the_exact_count():
    bounds = [[-0.025, -0.025, -0.05], [0.025, 0.025, 0.05]]
    for step, level, gripper in ((0.02, 1, "franka_panda"), (0.01, 2, "robotiq_2f85"), (0.1, 0, "umi_gripper"), (0.004, 0, "franka_panda")):
        spec = GridSpec(step=step, so3_level=level, gripper=gripper)
        lower, upper = pose_count_bounds(bounds, spec)
        assert lower <= GridPlan.build(bounds, spec).total <= upper


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_planning_waits_for_a_cpu_slot(ray_cluster, tmp_path):
    """With one CPU slot, no wait, and a big mesh upload holding it, a job submission is 429 naming the setting."""
    import threading

    import trimesh

    c = ControllerProcess(tmp_path, ray_cluster.address, extra_env={"GRASPGRID_MAX_CPU_REQUESTS": "1", "GRASPGRID_CPU_WAIT_S": "0"}).start()
    try:
        with c.client() as api:
            box = api.post("/v1/objects", params={"format": "ply"}, content=box_ply()).json()["object_id"]
            sphere = trimesh.exchange.ply.export_ply(trimesh.creation.icosphere(subdivisions=7, radius=0.04), encoding="binary")
            done, result = threading.Event(), {}

            def upload():
                with c.client(token=TOKEN) as other:
                    while True:  # a plan may hold the one slot when the sphere arrives: then it is 429, retry
                        result["r"] = other.post("/v1/objects", params={"format": "ply"}, content=sphere)
                        if result["r"].status_code != 429:
                            break
                done.set()

            t = threading.Thread(target=upload)
            t.start()
            busy = None
            body = {"object_id": box, "grid": {"step": 0.04, "so3_level": 0}, "simulate": False}
            while not done.is_set() and busy is None:
                r = api.post("/v1/plans", json=body)
                if r.status_code == 429:
                    busy = r
            t.join(120)
            assert result["r"].status_code == 201, result["r"].text
            assert busy is not None, "the upload finished before planning found the slot taken"
            assert "GRASPGRID_MAX_CPU_REQUESTS" in busy.json()["detail"]
            assert api.post("/v1/plans", json=body).status_code == 200  # the slot is free again
    finally:
        c.stop()
