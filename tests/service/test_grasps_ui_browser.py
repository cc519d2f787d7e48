"""The dashboard's grasps form (``#/grasps``) in a real headless Chromium against a real controller on the loopback
Ray cluster: sign in, pick the uploaded box, ask for 20 grasps in batches of 16, watch the job page reach
"succeeded" with the API's counts, and download the npz. No page error, failed request or CSP violation on the way.
Skips when no Chromium binary is found."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest
import trimesh

from tests.browser_helpers import launched_browser, require_chromium
from tests.ray_helpers import TOKEN, ControllerProcess

pytestmark = [pytest.mark.cluster, pytest.mark.slow]  # a browser and a real job: ~50 s


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    require_chromium()  # skip before starting anything
    c = ControllerProcess(tmp_path_factory.mktemp("gjui"), ray_cluster.address).start()
    yield c
    c.stop()


def _wait_until(cond, timeout: float = 240) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.3)


def test_the_grasps_form_runs_a_job_and_its_page_shows_progress_and_files(controller, tmp_path):
    with controller.client() as api:
        ply = trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), encoding="binary")
        r = api.post("/v1/objects", params={"format": "ply", "name": "gj-box"}, content=ply)
        assert r.status_code == 201, r.text
        oid = r.json()["object_id"]
        with launched_browser() as browser:
            context = browser.new_context(viewport={"width": 1400, "height": 1000}, accept_downloads=True)
            page = context.new_page()
            problems: list[str] = []
            page.on("pageerror", lambda e: problems.append(f"pageerror: {e}"))
            page.on("console", lambda m: m.type == "error" and problems.append(f"console: {m.text}"))
            page.on("response", lambda r: r.status >= 400 and problems.append(f"HTTP {r.status} {r.url}"))
            page.goto(controller.url + "/ui/")
            page.wait_for_selector("#login-form")
            page.fill("#token", TOKEN)
            page.click("#login-form button[type=submit]")
            page.wait_for_selector("#jobs table")
            page.click("nav a[href='#/grasps']")
            page.wait_for_selector(f"#grasps-object option[value='{oid}']", state="attached")
            page.select_option("#grasps-object", oid)
            page.fill("#grasps-n", "20")
            page.fill("#grasps-batch", "16")
            page.fill("#grasps-seed", "3")
            page.click("#grasps-submit")
            page.wait_for_selector("#grasp-job")
            gid = page.url.rsplit("/", 1)[-1]
            assert len(gid) == 32
            _wait_until(lambda: page.locator("#grasp-job [data-testid=state]").inner_text() in ("succeeded", "failed"))
            j = api.get(f"/v1/grasp-jobs/{gid}").json()
            assert j["state"] == "succeeded" and j["spec"]["n"] == 20 and j["spec"]["batch"] == 16 and j["spec"]["seed"] == 3
            _wait_until(lambda: page.locator("#grasp-job [data-testid=held]").inner_text() == "100 %")
            text = page.inner_text("#grasp-job")
            assert f"{j['progress']['simulated']:,} in {j['progress']['batches']} batches of 16" in text
            with page.expect_download() as dl:
                page.click("#grasp-job button:has-text('grasps.npz')")
            npz = np.load(io.BytesIO(open(dl.value.path(), "rb").read()))
            assert npz["transforms"].shape == (20, 4, 4)
            context.close()
    assert not problems, problems
