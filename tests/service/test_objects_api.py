"""Objects over HTTP (a real uvicorn controller on the loopback Ray cluster): the paged list with upload names,
mesh downloads (STL / OBJ / GLB / PLY read back with trimesh), the default simulation spec, and REST ``eps``
with units (the CLI's parser); plus the upload name kept in the results store, where exports take
``object_name`` from.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh

from graspgrid.io.export import ExportObject
from graspgrid.io.object_store import load_stored_object
from graspgrid.io.results_store import ResultsStore
from graspgrid.objects.mesh import load_object
from graspgrid.scoring.metrics import OMEGA_GRASPGRID_V1, OMEGA_PAPER, mm_deg
from scheduler.jobs import register_object
from scheduler.ledger import Ledger
from service.models import EvaluationRequest
from service.routes_evaluations import _submit
from service.settings import Settings
from tests.ray_helpers import ControllerProcess

BOXES = {"box_a": (0.05, 0.05, 0.10), "box_b": (0.04, 0.06, 0.08), "box_c": (0.03, 0.03, 0.03)}


def _ply(extents) -> bytes:
    return trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=extents), encoding="binary")


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("objects")
    c = ControllerProcess(tmp, ray_cluster.address).start()
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(controller):
    with controller.client() as client:
        yield client


@pytest.fixture(scope="module")
def uploaded(api) -> dict[str, str]:
    """name -> object id of three boxes, uploaded in the order of BOXES."""
    ids = {}
    for name, extents in BOXES.items():
        r = api.post("/v1/objects", params={"format": "ply", "name": name}, content=_ply(extents))
        assert r.status_code == 201, r.text
        ids[name] = r.json()["object_id"]
    return ids


@pytest.mark.cluster
def test_object_list_is_paged_newest_first_with_names(api, uploaded):
    everything = api.get("/v1/objects", params={"limit": 500}).json()
    assert everything["total"] == len(BOXES) == len(everything["objects"])
    assert [o["name"] for o in everything["objects"]] == list(reversed(BOXES))  # newest first
    assert {o["object_id"]: o["name"] for o in everything["objects"]} == {v: k for k, v in uploaded.items()}
    first = api.get("/v1/objects", params={"limit": 2}).json()
    rest = api.get("/v1/objects", params={"limit": 2, "offset": 2}).json()
    assert [o["object_id"] for o in first["objects"] + rest["objects"]] == [o["object_id"] for o in everything["objects"]]
    assert (first["limit"], first["offset"], len(first["objects"]), len(rest["objects"])) == (2, 0, 2, 1)
    vol = {o["name"]: o["volume"] for o in everything["objects"]}
    assert vol["box_b"] == pytest.approx(0.04 * 0.06 * 0.08, rel=1e-6)
    assert all(o["created_at"] > 0 for o in everything["objects"])
    # The same geometry uploaded again under another name is the same object, and keeps its first name.
    again = api.post("/v1/objects", params={"format": "ply", "name": "renamed"}, content=_ply(BOXES["box_a"]))
    assert again.status_code == 201 and again.json()["object_id"] == uploaded["box_a"] and again.json()["name"] == "box_a"
    assert api.get("/v1/objects").json()["total"] == len(BOXES)
    for bad in ({"limit": 0}, {"limit": 501}, {"offset": -1}):
        r = api.get("/v1/objects", params=bad)
        assert r.status_code == 422 and next(iter(bad)) in str(r.json()["detail"])


@pytest.mark.cluster
def test_object_list_needs_the_token(controller):
    import httpx

    assert httpx.get(controller.url + "/v1/objects", timeout=10).status_code == 401
    oid = "0123456789abcdef"
    assert httpx.get(controller.url + f"/v1/objects/{oid}/mesh", params={"format": "stl"}, timeout=10).status_code == 401


@pytest.mark.cluster
@pytest.mark.parametrize("fmt", ["stl", "obj", "glb", "ply"])
def test_mesh_download_reads_back_as_the_stored_solid(api, uploaded, fmt):
    oid = uploaded["box_b"]
    r = api.get(f"/v1/objects/{oid}/mesh", params={"format": fmt})
    assert r.status_code == 200, r.text
    assert r.headers["content-disposition"] == f'attachment; filename="box_b-{oid}.{fmt}"'
    mesh = trimesh.load(io.BytesIO(r.content), file_type=fmt, force="mesh", process=False)
    geometry = api.get(f"/v1/objects/{oid}/mesh").json()  # the JSON the viewers draw
    assert len(mesh.faces) * 3 == len(geometry["faces"])
    np.testing.assert_allclose(mesh.bounds, geometry["bounds"], atol=1e-6)
    assert mesh.volume == pytest.approx(0.04 * 0.06 * 0.08, rel=1e-5)
    # the downloaded file is an object again: same solid, same content-hash id (STL and OBJ keep float32 / text digits)
    if fmt in ("ply", "glb"):
        assert load_object(r.content, file_type=fmt).object_id == oid


@pytest.mark.cluster
def test_mesh_download_errors(api, uploaded):
    r = api.get("/v1/objects/" + "f" * 16 + "/mesh", params={"format": "stl"})
    assert r.status_code == 404 and "unknown object" in r.json()["detail"]
    bad = api.get(f"/v1/objects/{uploaded['box_a']}/mesh", params={"format": "step"})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "format"]


@pytest.mark.cluster
def test_default_simulation_spec(api):
    from graspgrid.simulation.spec import SimulationSpec

    assert api.get("/v1/simulation/default").json() == SimulationSpec().to_dict()


@pytest.mark.cluster
def test_evaluation_eps_with_units_over_rest(api):
    base = {"reference_job_id": "f" * 32, "sampler": "uniform", "n": 10}
    # units parse (validation passes), then the unknown reference answers 404
    ok = api.post("/v1/evaluations", json={**base, "eps": ["20mm", "5 mm-deg", 0.1, "0.2 rad"], "robust": {"eps": "10mm"}})
    assert ok.status_code == 404 and "unknown reference job" in ok.json()["detail"], ok.text
    for body, field in (
        ({**base, "eps": [0.1, "20 furlongs"]}, "eps[1]"),
        ({**base, "eps": ["twenty mm"]}, "eps[0]"),
        ({**base, "eps": ["2000mm"]}, "eps[0]"),  # 17.5 rad: over the 10 rad bound
        ({**base, "robust": {"eps": "5 inches"}}, "robust.eps"),
    ):
        r = api.post("/v1/evaluations", json=body)
        assert r.status_code == 422, r.text
        assert field in r.json()["detail"][0]["msg"], r.json()


def test_eps_units_are_stored_in_rad_under_the_requests_omega(tmp_path):
    """The stored spec holds rad: '20mm' is mm_deg(20, omega) under the request's omega, as the CLI's --eps reads it."""
    from cli.cmd_coverage import parse_eps as cli_parse_eps
    from tests.scheduler.test_evaluations import _finished_reference_without_ray

    ledger, store = Ledger(str(tmp_path / "ledger.sqlite")), ResultsStore(tmp_path / "store")
    try:
        ref = _finished_reference_without_ray(ledger, store)
        for omega, w in (("paper", OMEGA_PAPER), ("graspgrid-v1", OMEGA_GRASPGRID_V1)):
            req = EvaluationRequest(
                reference_job_id=ref, sampler="uniform", n=10, eps=["20mm", "5 mm-deg", 0.25], robust={"eps": "10 mm"}, omega=omega
            )
            status, created = _submit(req, ledger, store, Settings(dev_mode=True), None)
            ev = status.spec["evaluation"]
            assert created and ev["eps"] == pytest.approx([mm_deg(20, w), mm_deg(5, w), 0.25], rel=1e-12)
            assert ev["robust"]["eps"] == pytest.approx(mm_deg(10, w), rel=1e-12)
            assert cli_parse_eps("20mm", w) == ev["eps"][0] and cli_parse_eps("20 mm-deg", w) == ev["eps"][0]
    finally:
        ledger.close()


def test_upload_name_is_kept_in_the_store_for_exports(tmp_path):
    ledger, store = Ledger(str(tmp_path / "ledger.sqlite")), ResultsStore(tmp_path / "store")
    try:
        obj = load_object(_ply(BOXES["box_c"]), file_type="ply", name="little_cube")
        register_object(ledger, store, obj)
        register_object(ledger, store, load_object(_ply(BOXES["box_c"]), file_type="ply", name="other"))  # same solid
        assert store.object_name(obj.object_id) == "little_cube" == ledger.get_object(obj.object_id)["name"]
        loaded = load_stored_object(store, obj.object_id)
        assert loaded.name == "little_cube" and loaded.object_id == obj.object_id
        assert ExportObject.from_object(loaded, None).name == "little_cube"  # what export_grasps writes as object_name
        # an object stored before names were kept (no name file) is named by its id, as before
        (tmp_path / "store" / "objects" / f"{obj.object_id}.json").unlink()
        assert store.object_name(obj.object_id) is None and load_stored_object(store, obj.object_id).name == obj.object_id
    finally:
        ledger.close()
