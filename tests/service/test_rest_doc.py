"""docs/rest.md cannot go stale: every route of the OpenAPI schema has a curl example there (and every example names
a route that exists), and the page's Python blocks, run in order as one session, work against a live controller."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
import trimesh

from tests.gripper_files import boxes_yaml
from tests.ray_helpers import TOKEN, ControllerProcess

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "rest.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", DOC.read_text(), flags=re.S | re.M)


def _curl_examples() -> list[tuple[str, str]]:
    """(method, path) of every curl command of the page's bash blocks (continuation lines joined)."""
    out = []
    for block in _blocks("bash"):
        for cmd in block.replace("\\\n", " ").splitlines():
            if not re.match(r"\s*(gg)?curl\b", cmd):
                continue
            m = re.search(r"\$GG(/[^\s\"'?]*)", cmd)
            assert m, f"a curl example without a $GG URL: {cmd}"
            out.append(("POST" if re.search(r"-X POST|\s-F\s|--data-binary|\s-d\s", cmd) else "GET", m.group(1)))
    return out


def _schema_routes(monkeypatch, tmp_path) -> set[tuple[str, str]]:
    from service.app import create_app

    monkeypatch.setenv("GRASPGRID_TOKEN", TOKEN)
    monkeypatch.setenv("GRASPGRID_STORE", str(tmp_path / "store"))
    monkeypatch.setenv("GRASPGRID_LEDGER", str(tmp_path / "ledger.sqlite"))
    paths = create_app().openapi()["paths"]
    return {(method.upper(), p) for p, ops in paths.items() for method in ops}


def test_every_route_has_a_curl_example(monkeypatch, tmp_path):
    routes = _schema_routes(monkeypatch, tmp_path)
    assert ("POST", "/v1/jobs") in routes and len(routes) > 20
    patterns = {r: re.compile("^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(r[1])) + "$") for r in routes}
    covered: set[tuple[str, str]] = set()
    for method, path in _curl_examples():
        hits = {r for r, pat in patterns.items() if r[0] == method and pat.match(path)}
        assert hits, f"docs/rest.md: `{method} {path}` is no route of the API"
        covered |= hits
    missing = sorted(routes - covered)
    assert not missing, f"docs/rest.md has no curl example of {missing}"


@pytest.mark.cluster
@pytest.mark.slow
def test_python_examples_run(ray_cluster, tmp_path, monkeypatch):
    ctl = ControllerProcess(tmp_path, ray_cluster.address).start()
    try:
        work = tmp_path / "work"
        work.mkdir()
        box = trimesh.creation.box(extents=(0.05, 0.05, 0.10))
        (work / "box.ply").write_bytes(trimesh.exchange.ply.export_ply(box, encoding="binary"))
        (work / "gripper.yaml").write_text(boxes_yaml("doc_gripper"))
        monkeypatch.chdir(work)
        monkeypatch.setenv("GG", ctl.url)
        monkeypatch.setenv("TOKEN", TOKEN)
        scope: dict = {"__name__": "rest_md"}
        blocks = _blocks("python")
        assert len(blocks) >= 10
        for i, code in enumerate(blocks):
            try:
                exec(compile(code, f"docs/rest.md python block {i}", "exec"), scope)
            except Exception as e:
                raise AssertionError(f"docs/rest.md python block {i} failed: {type(e).__name__}: {e}\n{code}") from e
        assert scope["bench"].state == "succeeded" and scope["gs"].grasps == 40
        assert os.path.isfile(work / "coverage.png") and list((work / "results").glob("*.parquet"))
    finally:
        ctl.stop()
