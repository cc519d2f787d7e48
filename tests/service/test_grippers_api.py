"""Gripper uploads over HTTP: a real uvicorn controller on the two-node loopback Ray cluster.

Upload gripper files (raw YAML, or multipart with meshes), get one content-hash id per gripper (the same
on re-upload, one stored copy); bad files are 422 naming the field, oversize uploads 413 naming the setting.
A job with the uploaded box Panda (franka_panda_boxes under another name) filters and simulates on the
workers, which load it from the results store by id, exactly as the built-in does.
"""

from __future__ import annotations

import time

import pyarrow.dataset as ds
import pytest

from graspgrid.grippers import gripper_from_upload
from graspgrid.grippers.description import franka_panda_boxes
from graspgrid.io.chunkio import read_chunk
from tests.gripper_files import LEFT_BOUNDS, box_stl, boxes_yaml, mesh_part, two_boxes_stl
from tests.ray_helpers import ControllerProcess, submit_and_finish
from tests.service.test_api import box_ply

pytestmark = pytest.mark.cluster
MAX_GRIPPER_BYTES = 200_000
GRID = {"step": 0.04, "so3_level": 0}  # builtin box: 1,840 poses, 196 feasible with the box Panda
YAML = boxes_yaml("uploaded_panda_boxes")
ZERO_GAP_LEFT = "{name: left_finger, body: left_finger, box: {lo: [0.0, -0.0105, 0.0585], hi: [0.0265, 0.0105, 0.1122]}}"
ZERO_GAP_RIGHT = "{name: right_finger, body: right_finger, box: {lo: [-0.0265, -0.0105, 0.0585], hi: [0.0, 0.0105, 0.1122]}}"
ZERO_GAP = boxes_yaml(left=ZERO_GAP_LEFT, right=ZERO_GAP_RIGHT)  # the fingers touch when open; pads on their faces
for a, b in (
    ("[0.0399, -0.0089", "[0.0, -0.0089"),
    ("[0.0409, 0.0089", "[0.001, 0.0089"),
    ("[-0.0409,", "[-0.001,"),
    ("[-0.0399, 0.0089", "[0.0, 0.0089"),
):
    ZERO_GAP = ZERO_GAP.replace(a, b)


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("grippers")
    c = ControllerProcess(tmp, ray_cluster.address, extra_env={"GRASPGRID_MAX_GRIPPER_BYTES": str(MAX_GRIPPER_BYTES)}).start()
    c.tmp = tmp
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(controller):
    with controller.client() as client:
        yield client


@pytest.fixture(scope="module")
def uploaded(api):
    r = api.post("/v1/grippers", content=YAML.encode(), headers={"Content-Type": "application/yaml"})
    assert r.status_code == 201, r.text
    return r.json()


@pytest.fixture(scope="module")
def object_id(api):
    r = api.post("/v1/objects", params={"format": "ply", "name": "box"}, content=box_ply())
    assert r.status_code == 201, r.text
    return r.json()["object_id"]


def test_upload_returns_the_content_hash_id(api, controller, uploaded):
    expected = gripper_from_upload(YAML.encode(), {})
    assert uploaded == {
        "default": False,
        "id": expected.content_hash(),
        "name": "uploaded_panda_boxes",
        "source": "uploaded",
        "content_hash": expected.content_hash(),
        "max_opening": pytest.approx(0.0798),
        "num_parts": 3,
        "kinematics": "prismatic",
    }
    again = api.post("/v1/grippers", content=YAML.encode(), headers={"Content-Type": "application/yaml"})
    assert again.status_code == 200 and again.json() == uploaded  # same file: same id, nothing stored again
    as_form = api.post("/v1/grippers", files={"file": ("gripper.yaml", YAML.encode(), "application/yaml")})
    assert as_form.status_code == 200 and as_form.json()["id"] == uploaded["id"]
    stored = sorted(p.name for p in (controller.tmp / "store" / "grippers").iterdir())
    assert stored.count(f"{uploaded['id']}.json") == 1 and not [n for n in stored if n.startswith(".")]


def test_upload_with_mesh_files(api):
    text = boxes_yaml("mesh_fingered_panda", left=mesh_part("left_finger", "left_finger", "meshes/left.stl"))
    files = [("file", ("gripper.yaml", text.encode())), ("meshes", ("meshes/left.stl", box_stl(*LEFT_BOUNDS)))]
    r = api.post("/v1/grippers", files=files)
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "mesh_fingered_panda" and r.json()["num_parts"] == 3
    by_base_name = api.post("/v1/grippers", files=[files[0], ("meshes", ("left.stl", box_stl(*LEFT_BOUNDS)))])
    assert by_base_name.status_code == 200 and by_base_name.json()["id"] == r.json()["id"]


@pytest.mark.parametrize(
    "text,meshes,needle",
    [
        (boxes_yaml(extra="colour: red"), {}, "colour: Extra inputs are not permitted"),
        (boxes_yaml(left=mesh_part("left_finger", "left_finger", "left.stl")), {"left.stl": two_boxes_stl(*LEFT_BOUNDS)}, "not convex"),
        (ZERO_GAP, {}, "max_opening: the open fingers leave no gap"),
        (
            boxes_yaml(left=mesh_part("left_finger", "left_finger", "left.stl")),
            {},
            "parts.left_finger.mesh: mesh 'left.stl' was not supplied",
        ),
        (boxes_yaml(), {"stray.stl": b"solid x"}, "meshes: 'stray.stl' is not a mesh that a part names"),
        ("format: [unclosed", {}, "not valid YAML"),
    ],
    ids=["unknown_key", "non_convex_mesh", "zero_opening", "missing_mesh", "stray_mesh", "not_yaml"],
)
def test_bad_gripper_file_is_422_naming_the_problem(api, text, meshes, needle):
    files = [("file", ("gripper.yaml", text.encode()))] + [("meshes", (n, b)) for n, b in meshes.items()]
    r = api.post("/v1/grippers", files=files)
    assert r.status_code == 422 and needle in r.json()["detail"], r.text


def test_bad_forms_are_422(api):
    assert api.post("/v1/grippers", content=b"", headers={"Content-Type": "application/yaml"}).status_code == 422
    no_file = api.post("/v1/grippers", files={"meshes": ("left.stl", b"x")})
    assert no_file.status_code == 422 and "file" in no_file.json()["detail"]
    other = api.post("/v1/grippers", files={"file": ("g.yaml", YAML.encode())}, data={"colour": "red"})
    assert other.status_code == 422 and "colour" in other.json()["detail"]


def test_oversize_upload_is_413_naming_the_setting(api):
    big = YAML.encode() + b"#" + b"x" * MAX_GRIPPER_BYTES
    r = api.post("/v1/grippers", content=big, headers={"Content-Type": "application/yaml"})
    assert r.status_code == 413 and "GRASPGRID_MAX_GRIPPER_BYTES" in r.json()["detail"]
    meshes = [("meshes", (f"m{i}.stl", b"x" * (MAX_GRIPPER_BYTES // 4))) for i in range(5)]
    r = api.post("/v1/grippers", files=[("file", ("g.yaml", YAML.encode())), *meshes])
    assert r.status_code == 413 and "GRASPGRID_MAX_GRIPPER_BYTES" in r.json()["detail"]

    def chunked():  # no Content-Length: refused while streaming
        for _ in range(8):
            yield b"#" * (MAX_GRIPPER_BYTES // 4)

    r = api.post("/v1/grippers", content=chunked(), headers={"Content-Type": "application/yaml"})
    assert r.status_code == 413 and "GRASPGRID_MAX_GRIPPER_BYTES" in r.json()["detail"]


def test_list_and_get(api, uploaded):
    listed = api.get("/v1/grippers").json()["grippers"]
    by_id = {g["id"]: g for g in listed}
    assert {"franka_panda", "franka_panda_boxes", "robotiq_2f85", "umi_gripper"} <= set(by_id)
    assert by_id["franka_panda_boxes"]["source"] == "builtin"
    assert by_id["franka_panda_boxes"]["content_hash"] == franka_panda_boxes().content_hash()
    assert by_id["robotiq_2f85"]["kinematics"] == "linkage"
    assert by_id[uploaded["id"]] == uploaded
    assert api.get(f"/v1/grippers/{uploaded['id']}").json() == uploaded
    assert api.get("/v1/grippers/franka_panda").json()["source"] == "builtin"
    page = api.get("/v1/grippers", params={"limit": 1, "offset": 1}).json()
    assert [g["id"] for g in page["grippers"]] == [listed[1]["id"]]
    for unknown in ("f" * 16, "no_such_gripper"):
        r = api.get(f"/v1/grippers/{unknown}")
        assert r.status_code == 404 and f"unknown gripper '{unknown}'" in r.json()["detail"]


def test_job_gripper_is_checked(api, object_id, uploaded):
    body = {"object_id": object_id, "chunk_size": 512, "simulate": False}
    for unknown in ("f" * 16, "no_such_gripper"):
        r = api.post("/v1/jobs", json={**body, "grid": {**GRID, "gripper": unknown}})
        assert r.status_code == 422 and f"unknown gripper '{unknown}'" in r.json()["detail"], r.text
    path = api.post("/v1/jobs", json={**body, "grid": {**GRID, "gripper": "../grippers/x.yaml"}})
    assert path.status_code == 422  # names and ids only, never a path
    other = {**body, "simulate": True, "grid": {**GRID, "gripper": uploaded["id"]}, "simulation": {"gripper": "franka_panda"}}
    r = api.post("/v1/jobs", json=other)
    assert r.status_code == 422 and "simulation.gripper" in r.json()["detail"]
    stale = {**body, "simulate": True, "grid": {**GRID, "gripper": uploaded["id"]}, "simulation": {"gripper_hash": "0" * 16}}
    r = api.post("/v1/jobs", json=stale)
    assert r.status_code == 422 and "gripper_hash" in r.json()["detail"]


def _dataset_rows_and_meta(controller, job_id):
    base = controller.tmp / "store" / "jobs" / job_id / "dataset"
    files = sorted(base.rglob("chunk-*.parquet"))
    assert files, f"no chunk files under {base}"
    rows = ds.dataset(str(base), format="parquet", partitioning="hive").count_rows()
    return rows, read_chunk(files[0])[1]


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_job_with_uploaded_gripper_matches_the_builtin(api, controller, object_id, uploaded):
    """Filtering and simulation with the uploaded copy of franka_panda_boxes give the built-in's counts exactly."""
    body = {"object_id": object_id, "chunk_size": 512}
    mine = submit_and_finish(api, {**body, "grid": {**GRID, "gripper": uploaded["id"]}})
    builtin = submit_and_finish(api, {**body, "grid": {**GRID, "gripper": "franka_panda_boxes"}})
    assert mine["poses"]["total"] == builtin["poses"]["total"] == 1840
    assert mine["poses"]["feasible"] == builtin["poses"]["feasible"] > 0
    assert mine["poses"]["simulated"] == builtin["poses"]["simulated"] == mine["poses"]["feasible"]
    assert mine["poses"]["succeeded"] == builtin["poses"]["succeeded"]

    grid, sim = mine["spec"]["grid"], mine["spec"]["simulation"]  # the recorded spec names the gripper and its geometry
    assert (grid["gripper"], grid["gripper_hash"], grid["gripper_name"]) == (uploaded["id"], uploaded["id"], "uploaded_panda_boxes")
    assert (sim["gripper"], sim["gripper_hash"], sim["version"]) == (uploaded["id"], uploaded["id"], 3)
    assert builtin["spec"]["simulation"]["gripper_hash"] == franka_panda_boxes().content_hash()
    assert mine["grid_hash"] != builtin["grid_hash"]

    rows, meta = _dataset_rows_and_meta(controller, mine["job_id"])
    assert rows == mine["poses"]["feasible"]
    assert meta.grid_spec["gripper_name"] == "uploaded_panda_boxes" and meta.grid_spec["gripper_hash"] == uploaded["id"]
    assert meta.simulation_spec["gripper_hash"] == uploaded["id"]
    assert _dataset_rows_and_meta(controller, builtin["job_id"])[0] == rows

    # an evaluation names the uploaded gripper by id too
    ev = {"reference_job_id": mine["job_id"], "sampler": "uniform", "n": 20, "chunk_samples": 20, "simulate": False}
    wrong = api.post("/v1/evaluations", json={**ev, "gripper": "0123456789abcdef"})
    assert wrong.status_code == 422 and "unknown gripper '0123456789abcdef'" in wrong.json()["detail"]
    r = api.post("/v1/evaluations", json={**ev, "gripper": uploaded["id"]})
    assert r.status_code == 201, r.text
    eid = r.json()["evaluation_id"]
    deadline = time.monotonic() + 180
    while (e := api.get(f"/v1/evaluations/{eid}").json())["state"] in ("queued", "running"):
        assert time.monotonic() < deadline, e
        time.sleep(0.3)
    assert e["state"] == "succeeded", e
    assert e["spec"]["evaluation"]["gripper_hash"] == uploaded["id"] and e["samples"]["drawn"] == 20


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_uploaded_linkage_gripper_simulates_on_the_workers(api, object_id):
    """A linkage hand uploaded with its MJCF (the 2F-85 under another name) simulates exactly as the built-in."""
    from graspgrid import grippers

    text = (grippers.DATA_DIR / "robotiq_2f85.yaml").read_text().replace('name: "robotiq_2f85"', 'name: "uploaded_2f85"')
    mjcf = (grippers.DATA_DIR / "robotiq_2f85_linkage.xml").read_bytes()
    r = api.post("/v1/grippers", files=[("file", ("hand.yaml", text.encode())), ("meshes", ("robotiq_2f85_linkage.xml", mjcf))])
    assert r.status_code == 201, r.text
    gid = r.json()["id"]
    body = {"object_id": object_id, "chunk_size": 512}
    grid = {**GRID, "step": 0.06}  # 164 feasible 2F-85 grasps in 3 chunks: both workers, held and dropped ones
    mine = submit_and_finish(api, {**body, "grid": {**grid, "gripper": gid}})
    builtin = submit_and_finish(api, {**body, "grid": {**grid, "gripper": "robotiq_2f85"}})
    assert mine["state"] == builtin["state"] == "succeeded"
    for key in ("total", "feasible", "simulated", "succeeded"):
        assert mine["poses"][key] == builtin["poses"][key], key
    assert mine["poses"]["simulated"] == mine["poses"]["feasible"] > mine["poses"]["succeeded"] > 0
