"""Finding 5 over HTTP: uploads that explode after parsing got 500 (a GLB whose nodes form a cycle, a gripper
YAML nested 50,000 deep), took minutes and gigabytes (200k instancing nodes), or were stored with NaN /
Infinity and broke every job later. Now each is 422 with the reason, at once, and nothing is stored.
(The limits themselves are tested on the core in ``test_upload_expansion.py``.)"""

from __future__ import annotations

import time

import pytest

from tests.gripper_files import LEFT, boxes_yaml

from .test_upload_expansion import box_glb

pytestmark = pytest.mark.cluster


def _timed(fn):
    t0 = time.perf_counter()
    r = fn()
    return r, time.perf_counter() - t0


def test_a_glb_with_a_cycle_is_422(api):
    cyc = box_glb([{"mesh": 0, "children": [1]}, {"mesh": 0, "children": [0]}], [0])
    r, s = _timed(lambda: api.post("/v1/objects", params={"format": "glb"}, content=cyc))
    print(f"\nGLB node cycle: {r.status_code} in {s * 1e3:.0f} ms")
    assert r.status_code == 422 and "cycle" in r.json()["detail"], r.text


def test_a_glb_of_many_instancing_nodes_is_422_at_once(api):
    nodes = [{"children": list(range(1, 200_001))}] + [{"mesh": 0}] * 200_000
    data = box_glb(nodes, [0])
    r, s = _timed(lambda: api.post("/v1/objects", params={"format": "glb"}, content=data))
    print(f"\nGLB of {len(data) / 1e6:.1f} MB, 200,001 nodes: {r.status_code} in {s:.2f} s")
    assert r.status_code == 422 and "nodes, more than the limit" in r.json()["detail"], r.text
    assert api.get("/healthz").status_code == 200


def test_a_deeply_nested_gripper_yaml_is_422(api):
    r, s = _timed(
        lambda: api.post("/v1/grippers", content=b"a: " + b"[" * 50_000 + b"]" * 50_000, headers={"Content-Type": "application/yaml"})
    )
    print(f"\ngripper YAML nested 50,000 deep: {r.status_code} in {s * 1e3:.0f} ms")
    assert r.status_code == 422 and "nesting deeper" in r.json()["detail"], r.text


@pytest.mark.parametrize(
    "edit,field",
    [
        (lambda t: t.replace(LEFT, LEFT.replace("lo: [0.0399,", "lo: [.nan,")), "parts.1.box.lo.0"),
        (lambda t: t.replace("grasp_force: 70", "grasp_force: 1e400"), "grasp_force"),
    ],
)
def test_a_gripper_with_non_finite_numbers_is_422_and_not_stored(api, edit, field):
    before = [g["id"] for g in api.get("/v1/grippers").json()["grippers"]]
    text = edit(boxes_yaml())
    r = api.post("/v1/grippers", content=text.encode(), headers={"Content-Type": "application/yaml"})
    assert r.status_code == 422 and field in r.json()["detail"], r.text
    assert [g["id"] for g in api.get("/v1/grippers").json()["grippers"]] == before
