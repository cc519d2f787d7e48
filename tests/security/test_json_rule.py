"""Finding 1: non-finite JSON numbers (NaN, ±Infinity, 1e999) gave 500 — the 422 handler echoed the input
and could not serialise it — and the next request on the same connection was reset.

Now every route refuses them with 422 naming the field, and the same keep-alive connection answers the
next request. A hypothesis run sends hostile values (non-finite numbers, huge exponents and integers,
deep nesting) into every JSON field of every POST route of the live schema: never a 5xx.
"""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .conftest import Connection

pytestmark = pytest.mark.cluster

JOB = "f" * 32


def _body(obj, hostile: str) -> str:
    """``obj`` as JSON text with the placeholder string "@@" replaced by ``hostile`` (raw JSON text)."""
    return json.dumps(obj).replace('"@@"', hostile)


CASES = [
    ("/v1/jobs", {"object_id": "0" * 16, "grid": {"step": "@@"}}, "grid.step"),
    ("/v1/jobs", {"object_id": "0" * 16, "chunk_size": "@@"}, "chunk_size"),
    ("/v1/plans", {"object_id": "0" * 16, "grid": {"step": "@@"}}, "grid.step"),
    ("/v1/evaluations", {"reference_job_id": JOB, "sampler": "uniform", "n": 10, "eps": ["@@"]}, "eps[0]"),
    ("/v1/evaluations", {"reference_job_id": JOB, "sampler": "uniform", "n": 10, "robust": {"eps": "@@"}}, "robust.eps"),
    ("/v1/evaluations", {"reference_job_id": JOB, "sampler": "approach", "n": 10, "params": {"alpha": "@@"}}, "params.alpha"),
    (f"/v1/jobs/{JOB}/selection", {"robust_eps": "@@"}, "robust_eps"),
    (f"/v1/jobs/{JOB}/selection", {"robust_eps": 0.1, "omega": "@@"}, "omega"),
]


@pytest.mark.parametrize("hostile", ["NaN", "Infinity", "-Infinity", "1e999", "-1e999"])
@pytest.mark.parametrize("path,obj,field", CASES, ids=[f"{c[0].split('/')[2]}-{c[2]}" for c in CASES])
def test_non_finite_numbers_are_422_naming_the_field_and_the_connection_lives(controller, path, obj, field, hostile):
    conn = Connection(controller.url)
    try:
        status, data = conn.json("POST", path, _body(obj, hostile))
        assert status == 422, data
        assert f"body.{field}" in data["detail"] and "not a finite number" in data["detail"], data
        status, _, _ = conn.request("GET", "/healthz")  # the same socket
        assert status == 200
    finally:
        conn.close()


def test_validation_errors_never_echo_what_json_cannot_hold(controller):
    """A query parameter 'nan' reaches pydantic (not JSON): its 422 is still valid JSON naming the field."""
    conn = Connection(controller.url)
    try:
        status, data, _ = conn.request("POST", "/v1/objects?format=stl&scale=nan", b"solid x\nendsolid x\n")
        assert status == 422
        detail = json.loads(data)["detail"]
        assert any(d["loc"] == ["query", "scale"] for d in detail), detail
        assert conn.request("GET", "/healthz")[0] == 200
    finally:
        conn.close()


def test_deep_nesting_and_huge_integers_are_422(controller):
    conn = Connection(controller.url)
    try:
        deep = '{"object_id": "' + "0" * 16 + '", "grid": ' + "[" * 50_000 + "]" * 50_000 + "}"
        status, data = conn.json("POST", "/v1/jobs", deep)
        assert status == 422 and "nested deeper than" in data["detail"], data
        status, data = conn.json("POST", "/v1/jobs", '{"object_id": "' + "0" * 16 + '", "chunk_size": 1' + "0" * 5000 + "}")
        assert status == 422 and "JSON number" in data["detail"], data
        assert conn.request("GET", "/healthz")[0] == 200
    finally:
        conn.close()


# ------------------------------------------------------------------ the fuzz run

HOSTILE = st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999", "-1e400", "1e308", "-0.0", "1" + "0" * 400, "4.9e-324"])
DEPTH = st.integers(min_value=1, max_value=3000)


def _post_routes(schema: dict) -> list[tuple[str, list[str]]]:
    """(path with dummy ids, top-level JSON property names) of every POST route with a JSON body."""
    out = []
    comps = schema.get("components", {}).get("schemas", {})
    for path, ops in schema["paths"].items():
        op = ops.get("post")
        if not op:
            continue
        content = op.get("requestBody", {}).get("content", {})
        ref = content.get("application/json", {}).get("schema", {}).get("$ref", "")
        props = list(comps.get(ref.rsplit("/", 1)[-1], {}).get("properties", {})) if ref else []
        concrete = path.replace("{object_id}", "0" * 16).replace("{job_id}", JOB).replace("{evaluation_id}", JOB)
        out.append((concrete.replace("{gripper_id}", "x"), props or ["x"]))
    return out


@pytest.fixture(scope="module")
def post_routes(api):
    routes = _post_routes(api.get("/openapi.json").json())
    assert {"/v1/jobs", "/v1/plans", "/v1/evaluations", "/v1/objects", "/v1/grippers"} <= {p for p, _ in routes}
    return routes


@pytest.fixture(scope="module")
def conn(controller):
    c = Connection(controller.url)
    yield c
    c.close()


@settings(max_examples=250, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(data=st.data(), hostile=HOSTILE, depth=DEPTH, nest=st.booleans(), in_list=st.booleans())
def test_fuzz_hostile_json_never_5xx(post_routes, conn, data, hostile, depth, nest, in_list):
    path, props = data.draw(st.sampled_from(post_routes))
    field = data.draw(st.sampled_from(props))
    value = "[" * depth + hostile + "]" * depth if nest else hostile
    body = "{" + json.dumps(field) + ": " + (f"[{value}]" if in_list else value) + "}"
    status, raw, _ = conn.request("POST", path, body.encode(), {"Content-Type": "application/json"})
    assert status < 500, (path, body[:200], raw[:500])
    json.loads(raw)  # every answer is valid JSON
    assert conn.request("GET", "/healthz")[0] == 200  # the same connection still answers
