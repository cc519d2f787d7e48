"""Screenshots of the benchmark example in the dashboard: a live controller on the example's store, headless Chromium.

Starts ``graspgrid serve --store S --ledger L`` on a free loopback port with a one-off token (stopped by its pid at
the end), signs in through the tab's session storage as the dashboard does, and writes into ``--out``
(default docs/screenshots):

* ``benchmark-mug.png`` — ``/ui/benchmark.html?reference=JOB``: every scored set and sampler evaluation, plots;
* ``benchmark-mug-missed-3d.png`` — the 3D view of one set's missed reference grasps (``--missed-set`` label);
* ``benchmark-mug-grasps-3d.png`` — the 3D view of one set's own grasps: green held, red failed in simulation,
  blue infeasible (``--grasps-set`` label);
* ``benchmark-picker.png`` — the page opened from the nav (no reference): the succeeded jobs to choose from.

It also checks that the reference job's dashboard page links to its benchmark page and that no page scrolls
sideways at 1400 px. Needs Chromium and Playwright (``make ui-deps``).
Usage: ``python docs/benchmark_example/screenshots.py --store S --reference JOB [--missed-set noisy] [--grasps-set zhou]``.
"""

from __future__ import annotations

import argparse
import os
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from tests.browser_helpers import launched_browser  # noqa: E402  (the tests' Chromium launcher: system binary, SwiftShader)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(what: str, cond, timeout: float = 120.0, every: float = 0.3):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(every)
    raise TimeoutError(what)


def fits(page, what: str) -> None:
    w = page.evaluate("[document.documentElement.scrollWidth, document.documentElement.clientWidth]")
    assert w[0] <= w[1], f"{what}: the page is {w[0]} px wide in a {w[1]} px viewport"


def total(page) -> str:
    t = page.locator("[data-testid=grasp-total]")
    return t.inner_text() if t.count() else ""


def view_set(page, label: str, own_grasps: bool) -> str:
    """Show set ``label`` in the benchmark page's 3D view (missed reference grasps, or its own); the drawn total."""
    value = page.locator("#bench-3d option", has_text=label).first.get_attribute("value")
    page.select_option("#bench-3d", value=value)
    wait_until(f"{label}: 3D view", lambda: page.locator("#viewer[data-rendered]").count() and total(page))
    if own_grasps:
        before = total(page)
        page.check("#opt-grasps")
        wait_until(f"{label}: its own grasps", lambda: total(page) and total(page) != before)
    page.wait_for_timeout(1500)  # the mesh and markers drawn
    return total(page)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--store", required=True)
    p.add_argument("--ledger", default=None, help="default <store>/ledger.sqlite")
    p.add_argument("--reference", required=True)
    p.add_argument("--missed-set", default="noisy", help="label of the set whose missed reference grasps are shown")
    p.add_argument("--grasps-set", default="zhou", help="label of the set whose own grasps are shown")
    p.add_argument("--out", default=str(ROOT / "docs" / "screenshots"))
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    token, port = secrets.token_urlsafe(16), free_port()
    url = f"http://127.0.0.1:{port}"
    ledger = a.ledger or str(Path(a.store) / "ledger.sqlite")
    env = {**os.environ, "GRASPGRID_TOKEN": token}
    cmd = [sys.executable, "-m", "cli.main", "serve", "--store", a.store, "--ledger", ledger, "--port", str(port), "--workers", "1"]
    log = open("/tmp/graspgrid-screenshots-serve.log", "wb")  # noqa: SIM115  (closed in finally)
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        wait_until("controller /readyz", lambda: _ok(f"{url}/readyz"), timeout=180, every=1.0)
        with launched_browser() as browser:
            page = browser.new_context(viewport={"width": 1400, "height": 1000}).new_page()
            problems: list[str] = []
            page.on("pageerror", lambda e: problems.append(f"pageerror: {e}"))
            page.goto(url + "/ui/index.html")
            page.evaluate(f"sessionStorage.setItem('graspgrid.token', {token!r})")

            page.goto(f"{url}/ui/index.html#/jobs/{a.reference}")
            link = page.wait_for_selector("#benchmark-link", state="visible", timeout=60_000)
            assert link.get_attribute("href") == f"benchmark.html?reference={a.reference}", link.get_attribute("href")
            link.click()
            page.wait_for_url(f"**/benchmark.html?reference={a.reference}")
            rows = page.locator("[data-testid=benchmark-row]")
            wait_until("table rows", lambda: rows.count() >= 5)
            wait_until("plots", lambda: page.locator("[data-testid=benchmark-plot] img").count() >= rows.count(), timeout=120)
            print(f"benchmark page: {rows.count()} rows")
            for i in range(rows.count()):
                print("  " + " | ".join(rows.nth(i).inner_text().split("\t")))
            missed = view_set(page, a.missed_set, own_grasps=False)
            fits(page, "benchmark page")
            page.screenshot(path=str(out / "benchmark-mug.png"), full_page=True)
            page.locator("#viewer").screenshot(path=str(out / "benchmark-mug-missed-3d.png"))
            print(f"{a.missed_set}: {missed} missed reference grasps drawn")
            own = view_set(page, a.grasps_set, own_grasps=True)
            page.locator("#viewer").screenshot(path=str(out / "benchmark-mug-grasps-3d.png"))
            print(f"{a.grasps_set}: {own} of its grasps drawn")

            page.click("nav a:has-text('Benchmark')")
            page.wait_for_selector(f"[data-testid=reference-picker] a[href='benchmark.html?reference={a.reference}']", timeout=60_000)
            fits(page, "reference picker")
            page.screenshot(path=str(out / "benchmark-picker.png"), full_page=True)
            assert not problems, problems
        print(f"screenshots in {out}")
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


def _ok(u: str) -> bool:
    try:
        return httpx.get(u, timeout=5).status_code == 200
    except httpx.HTTPError:
        return False


if __name__ == "__main__":
    main()
