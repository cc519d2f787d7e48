"""Finding 8 (minor): cancelling a succeeded job returned 200 and set ``cancel_requested``; ``/docs`` loaded
Swagger from a CDN without integrity hashes and could not be opened by a browser (it needed the bearer
header); the trailing-slash redirect copied the request's Host header into ``Location``.

Now a cancel of a finished job is 409 and changes nothing; ``/docs`` is a static page with vendored assets
that fetches the schema with the dashboard's token (the browser test opens it after sign-in); redirects
are relative.
"""

from __future__ import annotations

import re

import pytest

from tests.ray_helpers import submit_and_finish

from .conftest import Connection

pytestmark = pytest.mark.cluster


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_cancelling_a_finished_job_is_a_409_no_op(api, box_id):
    job = submit_and_finish(api, {"object_id": box_id, "grid": {"step": 0.04, "so3_level": 0}, "chunk_size": 256, "simulate": False})
    r = api.post(f"/v1/jobs/{job['job_id']}/cancel")
    assert r.status_code == 409 and "already succeeded" in r.json()["detail"], r.text
    after = api.get(f"/v1/jobs/{job['job_id']}").json()
    assert after["state"] == "succeeded" and after["cancel_requested"] is False


def test_docs_are_served_from_this_origin_only(controller, api):
    conn = Connection(controller.url, token=None)
    try:
        status, html, headers = conn.request("GET", "/docs")
        assert status == 200 and b"swagger-ui" in html
        assert "default-src 'self'" in headers["content-security-policy"]
        assert not re.search(rb"(src|href)=\"(https?:)?//", html), html  # nothing from another origin
        for asset in re.findall(rb"(?:src|href)=\"(/ui/[^\"]+)\"", html):
            s, body, _ = conn.request("GET", asset.decode())
            assert s == 200 and len(body) > 100, asset
        assert conn.request("GET", "/openapi.json")[0] == 401  # the schema still needs the token
    finally:
        conn.close()
    assert api.get("/openapi.json").status_code == 200


def test_redirects_are_relative(controller):
    conn = Connection(controller.url)
    try:
        status, _, headers = conn.request("GET", "/v1/jobs/", headers={"Host": "evil.example:1234"})
    finally:
        conn.close()
    assert 300 <= status < 400
    location = headers.get("location", "")
    assert location.startswith("/v1/jobs") and "evil" not in location, headers
