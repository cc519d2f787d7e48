"""The dashboard at /ui in a real headless Chromium against a real uvicorn controller on the loopback Ray cluster.

Sign in with a wrong token (the error shows, the field inside its card) and the right one (kept in
sessionStorage only), submit a job on a box mesh through the form, watch its progress reach 100 %
on the jobs list (the upload's name beside the id), open its page (the simulation spec summarised as
the default, the full spec collapsible; the object's mesh downloads as STL) and 3D view (a non-blank
WebGL render whose grasp count is the API's), submit an evaluation through the evaluation form (ε
with units, parameters shown as written: π/6), then its page (coverage plot and missed grasps); the
submit form offers the uploaded object. ``/docs`` opens in the signed-in tab and, through its own
sign-in form, in a new tab. Every page at 1400 px wide has no horizontal scroll. No page error and
no CSP violation on the way.

Screenshots go to ``$GRASPGRID_SCREENSHOTS`` (``docs/screenshots`` to refresh the README's) or
the test's tmp dir. Skips when no Chromium binary is found.
"""

from __future__ import annotations

import json
import re
import time

import httpx
import pytest
import trimesh

from tests.browser_helpers import image_stats, launched_browser, require_chromium, screenshot_dir, share_near
from tests.ray_helpers import TOKEN, ControllerProcess

pytestmark = pytest.mark.cluster

SUCCESS_GREEN = "#1a9850"
STEP = 0.03  # the submitted job: builtin-size box, 3 chunks of 2,048 poses, 548 feasible grasps simulated
WIDTH = 1400  # px: the viewport every page must fit without horizontal scrolling
MISSED_PURPLE = "#7b3294"


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    require_chromium()  # skip before starting anything
    tmp = tmp_path_factory.mktemp("ui")
    c = ControllerProcess(tmp, ray_cluster.address).start()
    c.tmp = tmp
    yield c
    c.stop()


@pytest.fixture(scope="module")
def page(controller):
    with launched_browser() as browser:
        context = browser.new_context(viewport={"width": WIDTH, "height": 1000}, accept_downloads=True)
        pg = context.new_page()
        pg.problems = []  # page errors, failed requests to other origins, CSP violations
        pg.on("pageerror", lambda e: pg.problems.append(f"pageerror: {e}"))
        pg.on("console", lambda m: m.type == "error" and "status of" not in m.text and pg.problems.append(f"console: {m.text}"))
        # HTTP errors by URL; the ones expected are the wrong token's 401 and the bad ε's 422
        expected = (
            lambda r: r.status == 401 and "/v1/jobs?limit=1" in r.url,
            lambda r: r.status == 422 and r.url.endswith("/v1/evaluations"),
        )
        pg.on("response", lambda r: r.status >= 400 and not any(e(r) for e in expected) and pg.problems.append(f"HTTP {r.status} {r.url}"))
        pg.on(
            "request",
            lambda r: (
                not r.url.startswith((controller.url, "blob:", "data:")) and pg.problems.append(f"request to another origin: {r.url}")
            ),
        )
        yield pg
        context.close()


def _wait_until(cond, timeout: float = 30) -> None:
    # page.wait_for_function evaluates its predicate as a string: the page's CSP (no unsafe-eval) refuses that.
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.2)


def _int(text: str) -> int:
    return int(re.sub(r"[^0-9]", "", text))


def _fits(page, where: str) -> None:
    """The page is no wider than the viewport: nothing scrolls sideways."""
    w = page.evaluate("[document.documentElement.scrollWidth, document.documentElement.clientWidth]")
    assert w[0] <= w[1], f"{where}: the page is {w[0]} px wide in a {w[1]} px viewport"


def _inside(page, inner: str, outer: str) -> None:
    a, b = page.locator(inner).bounding_box(), page.locator(outer).bounding_box()
    assert b["x"] <= a["x"] and a["x"] + a["width"] <= b["x"] + b["width"] + 0.5, (inner, a, outer, b)


def test_shell_is_public_strict_and_holds_no_data(controller):
    r = httpx.get(controller.url + "/ui/", timeout=10)
    assert r.status_code == 200 and '<script type="module" src="app.js">' in r.text
    csp = r.headers["content-security-policy"]
    for part in ("default-src 'self'", "script-src 'self'", "img-src 'self' blob: data:", "connect-src 'self'", "frame-ancestors 'none'"):
        assert part in csp
    assert "unsafe-inline" not in csp and "unsafe-eval" not in csp
    assert r.headers["x-content-type-options"] == "nosniff"
    js = httpx.get(controller.url + "/ui/vendor/three/three.module.min.js", timeout=10)
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]
    assert js.headers["content-security-policy"] == csp
    missing = httpx.get(controller.url + "/ui/no-such-file.js", timeout=10)
    assert missing.status_code == 404 and missing.headers["content-security-policy"] == csp
    # the data routes behind it need the token
    assert httpx.get(controller.url + "/v1/jobs", timeout=10).status_code == 401
    assert httpx.get(controller.url + "/v1/objects/0123456789abcdef/mesh", timeout=10).status_code == 401


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_dashboard_end_to_end(controller, page, tmp_path):
    shots = screenshot_dir(tmp_path)
    ui = controller.url + "/ui/"

    page.goto(controller.url + "/docs")  # no token in this tab yet: the API page says where to sign in
    page.wait_for_selector("#signin:not([hidden])")
    assert page.locator(".opblock").count() == 0
    page.goto(ui)
    page.wait_for_selector("#login-form")
    assert page.url.endswith("#/login")
    page.fill("#token", "not-the-token-0000000000")
    page.click("#login-form button[type=submit]")
    page.wait_for_selector("#login-error.alert")
    assert "Wrong token" in page.inner_text("#login-error")
    _inside(page, "#token", "#login-form")  # the token field and the error stay inside the card
    _inside(page, "#login-error", "#login-form")
    _fits(page, "sign-in")
    page.screenshot(path=str(shots / "login.png"))

    page.fill("#token", TOKEN)
    page.click("#login-form button[type=submit]")
    page.wait_for_selector("#jobs table")
    assert page.evaluate("sessionStorage.getItem('graspgrid.token')") == TOKEN
    assert TOKEN not in page.url and page.context.cookies() == []

    # The API page opens in the signed-in tab: vendored Swagger UI loads the schema with the tab's token.
    page.goto(controller.url + "/docs")
    page.wait_for_selector(".opblock-summary-path", timeout=30_000)
    paths = page.locator(".opblock-summary-path").all_inner_texts()
    assert "/v1/jobs" in [p.replace("\u200b", "") for p in paths], paths[:20]
    assert "/v1/objects/{object_id}/mesh" in [p.replace("\u200b", "") for p in paths]
    _fits(page, "/docs")
    # A new tab has no token (sessionStorage is per tab): /docs asks for it itself, then shows the API.
    tab = page.context.new_page()
    tab.on("pageerror", lambda e: page.problems.append(f"pageerror in the new tab: {e}"))
    tab.goto(controller.url + "/docs")
    tab.wait_for_selector("#signin:not([hidden])")
    tab.fill("#docs-token", "not-the-token-0000000000")
    tab.click("#signin button[type=submit]")
    tab.wait_for_selector("#docs-error:has-text('401')")
    assert tab.locator(".opblock").count() == 0
    tab.fill("#docs-token", TOKEN)
    tab.click("#signin button[type=submit]")
    tab.wait_for_selector(".opblock-summary-path", timeout=30_000)
    assert tab.evaluate("sessionStorage.getItem('graspgrid.token')") == TOKEN
    tab.close()
    page.goto(ui)
    page.wait_for_selector("#jobs table")
    assert page.get_attribute("#api-docs-link", "href") == "/docs"

    box = tmp_path / "box.ply"
    box.write_bytes(trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), encoding="binary"))
    page.click("nav >> text=Submit")
    page.wait_for_selector("#submit-form")
    page.set_input_files("#mesh", str(box))
    page.fill("#step", str(STEP))
    page.select_option("#level", "0")
    page.fill("#chunk", "2048")
    assert page.is_checked("#simulate")
    # The first click uploads and shows the job's size (POST /v1/plans); nothing is submitted yet.
    page.click("#submit-form button[type=submit]")
    page.wait_for_selector("#plan-size:has-text('poses'), #submit-status.alert", timeout=30_000)
    from graspgrid.geometry.grid import GridPlan, GridSpec

    expected = GridPlan.build(trimesh.creation.box(extents=(0.05, 0.05, 0.10)).bounds, GridSpec(step=STEP, so3_level=0, chunk_size=2048))
    assert f"{expected.total:,} poses in {expected.num_chunks:,} chunks" in page.inner_text("#plan-size"), page.inner_text("#submit-status")
    assert page.is_hidden("#confirm-row") and page.inner_text("#submit-button") == "Submit the job"
    # The planner's estimate follows (POST /v1/plans?budget_s=5): feasible and held with their intervals.
    page.wait_for_selector("#plan-estimate:has-text('Estimated'), #plan-estimate:has-text('No estimate')", timeout=60_000)
    text = page.inner_text("#plan-estimate")
    assert "feasible (95 %" in text and "held" in text and "CPU-s" in text, text
    _fits(page, "submit form, size and estimate shown")
    page.click("#submit-form button[type=submit]")
    page.wait_for_selector("tr.new, #submit-status.alert", timeout=30_000)
    assert page.locator("tr.new").count() == 1, page.inner_text("#submit-status")
    job_id = page.get_attribute("tr.new", "data-job-id")
    assert re.fullmatch(r"[0-9a-f]{32}", job_id)

    # The list polls the API: the row's chunk bar climbs to 100 % and the state ends succeeded.
    row = f"tr[data-job-id='{job_id}']"
    seen, deadline = [], time.monotonic() + 240
    while time.monotonic() < deadline:
        pct = page.inner_text(f"{row} [data-testid=job-progress]")
        state = page.inner_text(f"{row} [data-testid=state]")
        if not seen or seen[-1] != pct:
            seen.append(pct)
        if state not in ("queued", "running"):
            break
        page.wait_for_timeout(300)
    page.wait_for_timeout(1800)  # one more poll after the finish
    assert page.inner_text(f"{row} [data-testid=state]") == "succeeded", seen
    assert page.inner_text(f"{row} [data-testid=job-progress]") == "100 %"
    values = [int(s.split()[0]) for s in seen]
    assert values == sorted(values), seen  # progress never goes backwards
    assert page.inner_text(f"{row} [data-testid=object-name]") == "box"  # the upload's name beside the id
    _fits(page, "jobs list")

    with controller.client() as api:
        job = api.get(f"/v1/jobs/{job_id}").json()
    succeeded = job["poses"]["succeeded"]
    assert job["state"] == "succeeded" and job["poses"]["simulated"] == job["poses"]["feasible"] > 0 and succeeded > 0
    assert _int(page.inner_text(f"{row} [data-testid=succeeded]")) == succeeded

    # Job page: counts from the API, and the 3D view of the object with its successful grasps.
    page.click(f"{row} a[href='#/jobs/{job_id}']")
    page.wait_for_selector("#viewer[data-rendered]", timeout=60_000)
    assert _int(page.inner_text("[data-testid=grasp-total]")) == succeeded
    assert _int(page.inner_text("[data-testid=grasps-shown]")) == min(succeeded, 500)
    page.wait_for_selector("text=Chunk files")
    stats = image_stats(page.locator("#viewer").screenshot())
    assert stats["foreground"] > 0.02 and stats["distinct"] >= 6, (stats["foreground"], stats["distinct"])
    assert share_near(stats, SUCCESS_GREEN) > 0.0005  # success markers are drawn in green
    page.locator("#viewer").screenshot(path=str(shots / "job-3d.png"))
    # The simulation spec: the form sent the default, so the summary says so; the full spec is one click away.
    assert "default spec" in page.inner_text("[data-testid=sim-summary]")
    assert page.inner_text("dl.kv [data-testid=object-name]") == "box"
    _fits(page, "job page")
    page.screenshot(path=str(shots / "job.png"), full_page=True)
    page.click("[data-testid=sim-details] summary")
    assert '"timestep": 0.002' in page.inner_text("[data-testid=sim-details] pre")
    _fits(page, "job page, full simulation spec open")
    # The object's mesh, as a file (GET /v1/objects/{id}/mesh?format=stl): the uploaded box again.
    with page.expect_download() as dl:
        page.click("[data-testid=mesh-stl]")
    stl = trimesh.load(dl.value.path(), file_type="stl", force="mesh")
    assert stl.volume == pytest.approx(0.05 * 0.05 * 0.10, rel=1e-5)

    # All grasps, not only successes: the total is the job's feasible (= simulated) count.
    page.uncheck("#opt-successes_only")
    page.wait_for_selector(f"[data-testid=grasp-total]:text-is('{job['poses']['feasible']:,}')")

    # An evaluation of a sampler against that job, through the evaluation form (reached from the job page).
    page.click("#evaluate-link")
    page.wait_for_selector(f"#eval-reference option[value='{job_id}']", state="attached")
    assert page.input_value("#eval-reference") == job_id and "box" in page.inner_text(f"#eval-reference option[value='{job_id}']")
    page.select_option("#eval-sampler", "antipodal")
    page.fill("#eval-params", "alpha=pi/6")
    page.fill("#eval-n", "200")
    page.fill("#eval-chunk", "100")
    page.fill("#eval-eps", "nonsense")
    page.click("#eval-submit")  # a bad ε: the controller's 422 names the field, nothing is created
    page.wait_for_selector("#eval-status.alert")
    assert "eps[0]" in page.inner_text("#eval-status"), page.inner_text("#eval-status")
    page.fill("#eval-eps", "20mm, 40 mm-deg")
    assert page.inner_text("#eval-status") == ""  # the edit cleared the refusal
    _fits(page, "evaluation form")
    page.screenshot(path=str(shots / "evaluate.png"), full_page=True)
    page.click("#eval-submit")
    page.wait_for_url(re.compile(r".*#/evaluations/[0-9a-f]{32}$"), timeout=30_000)
    eid = page.url.rsplit("/", 1)[-1]
    page.wait_for_selector("[data-testid=evaluation-result]", timeout=240_000)
    page.wait_for_selector("img.plot", timeout=30_000)
    _wait_until(lambda: page.locator("img.plot").evaluate("img => img.complete && img.naturalWidth") > 100)
    page.wait_for_selector("#viewer[data-rendered]", timeout=60_000)
    with controller.client() as api:
        ev = api.get(f"/v1/evaluations/{eid}").json()
    from graspgrid.scoring.metrics import mm_deg

    assert ev["spec"]["evaluation"]["eps"] == pytest.approx([mm_deg(20), mm_deg(40)], rel=1e-12)  # units read as the CLI does
    shown = page.inner_text("dd [data-testid=params]")  # as written, not 0.5235987755982988; the defaults filled in beside
    assert shown.startswith("α = π/6") and "0.52" not in shown, shown
    missed = min(20, ev["result"]["references"])
    assert _int(page.inner_text("[data-testid=grasp-total]")) == missed
    stats = image_stats(page.locator("#viewer").screenshot())
    assert stats["foreground"] > 0.02 and share_near(stats, MISSED_PURPLE) > 0.0002
    _fits(page, "evaluation page")
    page.screenshot(path=str(shots / "evaluation.png"), full_page=True)
    page.click("nav >> text=Jobs")
    page.wait_for_selector(f"tr[data-evaluation-id='{eid}'] [data-testid=params]")
    assert page.inner_text(f"tr[data-evaluation-id='{eid}'] [data-testid=params]") == shown
    _fits(page, "jobs list with an evaluation")
    page.screenshot(path=str(shots / "jobs.png"), full_page=True)

    # The submit form offers the uploaded object by name; picking it needs no upload to show the size.
    page.click("nav >> text=Submit")
    page.wait_for_selector(f"#object-source option[value='{job['object_id']}']", state="attached")
    assert page.inner_text(f"#object-source option[value='{job['object_id']}']").startswith("box (")
    page.select_option("#object-source", job["object_id"])
    assert page.is_hidden("#mesh")
    page.fill("#step", str(STEP))
    page.select_option("#level", "0")
    page.fill("#chunk", "2048")
    page.click("#submit-form button[type=submit]")
    page.wait_for_selector("#plan-size:has-text('poses'), #submit-status.alert", timeout=30_000)
    assert f"{expected.total:,} poses in {expected.num_chunks:,} chunks" in page.inner_text("#plan-size"), page.inner_text("#submit-status")
    _fits(page, "submit form")

    # Signing out forgets the token; the next data page asks for it again.
    page.click("#logout")
    page.wait_for_selector("#login-form")
    assert page.evaluate("sessionStorage.getItem('graspgrid.token')") is None
    assert page.problems == [], page.problems


@pytest.mark.slow  # after test_dashboard_end_to_end (slow), on the job it made
def test_graspgrid_view_of_the_same_job(controller, tmp_path, capsys):
    """``graspgrid view --job`` on the controller's store draws the grasps the dashboard drew (same subsample)."""
    from cli.main import main

    with controller.client() as api:
        done = [j for j in api.get("/v1/jobs").json()["jobs"] if j["state"] == "succeeded"]
        if not done:
            pytest.skip("no finished job: the end-to-end test did not get that far")
        job = done[0]
        served = api.get(f"/v1/jobs/{job['job_id']}/grasps", params={"limit": 50, "successes_only": True}).json()
    glb = tmp_path / "job.glb"
    capsys.readouterr()
    args = ["view", "--job", job["job_id"], "--store", controller.env["GRASPGRID_STORE"], "--successes-only", "--max", "50"]
    assert main([*args, "--glb", str(glb)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["total"] == served["total"] == job["poses"]["succeeded"]
    assert summary["shown"] == served["shown"] == min(50, job["poses"]["succeeded"])
    scene = trimesh.load(glb, force="scene")
    assert len([n for n in scene.geometry if n.startswith("marker_")]) == served["shown"]
    html = tmp_path / "job.html"
    assert main([*args, "--out", str(html)]) == 0
    inlined = json.loads(re.search(r'<script type="application/json" id="grasp-data">(.*?)</script>', html.read_text(), re.S).group(1))
    assert inlined["grasps"]["positions"] == served["positions"] and inlined["grasps"]["labels"] == served["labels"]

    # an evaluation of it: the missed reference grasps, as the API serves them
    with controller.client() as api:
        evals = [e for e in api.get("/v1/evaluations").json()["evaluations"] if e["state"] == "succeeded"]
        if not evals:
            return
        eid = evals[0]["evaluation_id"]
        missed = api.get(f"/v1/evaluations/{eid}/grasps", params={"which": "missed"}).json()
    out = tmp_path / "missed.html"
    capsys.readouterr()
    assert main(["view", "--evaluation", eid, "--store", controller.env["GRASPGRID_STORE"], "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["total"] == missed["total"] == missed["counts"]["missed"] > 0
