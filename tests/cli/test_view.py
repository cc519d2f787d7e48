"""``graspgrid view``: one self-contained HTML file that renders in headless Chromium, and a GLB scene.

The grasps are a real chunk of the builtin box (``graspgrid filter`` then ``graspgrid simulate``
on it), so the markers carry real success / failure labels.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pyarrow.parquet as pq
import pytest
import trimesh

from cli.main import main
from graspgrid.io import viewer
from tests.browser_helpers import image_stats, launched_browser, share_near

CHUNK_ARGS = ["--object", "builtin:box", "--step", "0.02", "--level", "0", "--chunk-size", "2048"]


@pytest.fixture(scope="module")
def chunk_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("chunk")
    assert main(["filter", *CHUNK_ARGS, "--chunk", "3", "--out", str(out)]) == 0
    assert main(["simulate", "--object", "builtin:box", "--chunks", str(out), "--threads", "1"]) == 0
    (path,) = out.rglob("chunk-*.parquet")
    return path


def _view(capsys, *args) -> dict:
    capsys.readouterr()
    assert main(["view", *args]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_html_is_self_contained_and_renders(chunk_file, tmp_path, capsys):
    table = pq.read_table(chunk_file)
    codes = viewer.label_codes(table)
    assert (codes == viewer.LABEL_CODE["success"]).any() and (codes == viewer.LABEL_CODE["failure"]).any()
    out = tmp_path / "view.html"
    summary = _view(capsys, "--chunk", str(chunk_file), "--object", "builtin:box", "--max", "150", "--out", str(out))
    assert summary["total"] == table.num_rows and summary["shown"] == min(150, table.num_rows)

    html = out.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", html, re.I)  # no external resource
    assert not re.search(r"""(import\s*\(?\s*|from\s*)["']https?://""", html)  # no module fetched from the web
    assert not re.search(r"url\(\s*[\"']?https?://", html)
    assert not re.search(r"<script[^>]*\ssrc\s*=", html, re.I)  # every script is inline

    with launched_browser() as browser:
        page = browser.new_page(viewport={"width": 1000, "height": 760})
        requests, errors = [], []
        page.on("request", lambda r: requests.append(r.url))
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(out.as_uri())
        page.wait_for_selector("body[data-rendered]", timeout=60_000)
        assert page.get_attribute("body", "data-rendered") == str(summary["shown"])
        text = page.inner_text("#summary")
        assert text == f"{summary['shown']:,} of {summary['total']:,} grasps drawn"
        stats = image_stats(page.locator("#view").screenshot())
        page.close()
    assert errors == []
    assert all(u.startswith(("file:", "blob:", "data:")) for u in requests), requests
    assert stats["foreground"] > 0.02 and stats["distinct"] >= 6
    assert share_near(stats, viewer.LABEL_COLORS["success"]) > 0.0002
    assert share_near(stats, viewer.LABEL_COLORS["failure"]) > 0.0002


def test_glb_has_one_marker_per_drawn_grasp(chunk_file, tmp_path, capsys):
    glb = tmp_path / "view.glb"
    summary = _view(capsys, "--chunk", str(chunk_file), "--object", "builtin:box", "--max", "40", "--glb", str(glb))
    scene = trimesh.load(glb, force="scene")
    markers = [n for n in scene.geometry if n.startswith("marker_")]
    assert summary["shown"] == 40 and len(markers) == 40
    assert "object" in scene.geometry
    # the same deterministic subsample as the payload: label per marker
    expected = viewer.table_payload(pq.read_table(chunk_file), max_n=40)
    names = [viewer.LABELS[c] for c in expected["labels"]]
    assert sorted(m.split("_", 2)[2] for m in markers) == sorted(names)
    box = scene.geometry["object"]
    assert np.allclose(box.extents, [0.05, 0.05, 0.10], atol=1e-6)


def test_successes_only_and_deterministic_subsample(chunk_file, tmp_path, capsys):
    a, b = tmp_path / "a.html", tmp_path / "b.html"
    s1 = _view(capsys, "--chunk", str(chunk_file), "--object", "builtin:box", "--successes-only", "--max", "5", "--out", str(a))
    _view(capsys, "--chunk", str(chunk_file), "--object", "builtin:box", "--successes-only", "--max", "5", "--out", str(b))
    assert a.read_bytes() == b.read_bytes()
    assert s1["counts"] == {**dict.fromkeys(viewer.LABELS, 0), "success": s1["total"]} and s1["shown"] == min(5, s1["total"])


def test_npy_poses_need_the_object(tmp_path, capsys):
    T = np.tile(np.eye(4), (7, 1, 1))
    T[:, 0, 3] = np.linspace(-0.1, 0.1, 7)
    poses = tmp_path / "p.npy"
    np.save(poses, T)
    assert main(["view", "--poses", str(poses), "--out", str(tmp_path / "x.html")]) == 2
    assert "--object" in capsys.readouterr().err
    s = _view(capsys, "--poses", str(poses), "--object", "builtin:box", "--out", str(tmp_path / "p.html"))
    assert s["total"] == 7 and s["counts"]["unsimulated"] == 7
