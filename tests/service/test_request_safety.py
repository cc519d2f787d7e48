"""Hostile sampler parameters against a real uvicorn controller over HTTP: an answer of 422 at once, and the
controller stays live (``/healthz`` answers during and after the request, SIGTERM still stops it).

``pi*9**9**9`` is a number of about 370 million digits; a controller that evaluated it would hold
the GIL for minutes. The request names a reference job that does not exist: the 422 arrives
instead of the 404, so the parameters are parsed before the reference is looked up.
"""

from __future__ import annotations

import signal
import threading
import time

import httpx
import pytest

from tests.ray_helpers import ControllerProcess

pytestmark = pytest.mark.cluster

TOWER = "pi*9**9**9"
NO_SUCH_JOB = "f" * 32


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("safety")
    c = ControllerProcess(tmp, ray_cluster.address).start()
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(controller):
    with controller.client() as client:
        yield client


def _evaluation(params: dict, sampler: str = "approach") -> dict:
    return {"reference_job_id": NO_SUCH_JOB, "sampler": sampler, "params": params, "n": 10}


def _reasons(r: httpx.Response) -> str:
    detail = r.json()["detail"]
    return detail if isinstance(detail, str) else " | ".join(d["msg"] for d in detail)


class HealthPoller(threading.Thread):
    """Polls /healthz in a loop (each poll with a 5 s timeout) until stopped; records the status codes."""

    def __init__(self, url: str):
        super().__init__(daemon=True)
        self.url, self.codes, self.halt = url, [], threading.Event()

    def run(self) -> None:
        with httpx.Client(timeout=5) as client:
            while not self.halt.is_set():
                try:
                    self.codes.append(client.get(self.url + "/healthz").status_code)
                except httpx.HTTPError as e:
                    self.codes.append(type(e).__name__)


def test_exponent_tower_is_rejected_at_once_and_the_controller_stays_live(controller, api):
    poller = HealthPoller(controller.url)
    poller.start()
    try:
        while not poller.codes:  # the poller is running before the request goes out
            time.sleep(0.01)
        t0 = time.monotonic()
        r = api.post("/v1/evaluations", json=_evaluation({"alpha": TOWER, "beta": 0}), timeout=10)
        elapsed = time.monotonic() - t0
        during = len(poller.codes)
        after = httpx.get(controller.url + "/healthz", timeout=5)
    finally:
        poller.halt.set()
        poller.join(10)
    assert r.status_code == 422, r.text
    assert "parameter 'alpha': '**' (power) is not allowed" in _reasons(r)
    assert elapsed < 1.0, f"the 422 took {elapsed:.3f} s"
    assert after.status_code == 200 and after.json()["status"] == "ok"
    assert during >= 1 and set(poller.codes) == {200}, poller.codes[-20:]


@pytest.mark.parametrize(
    "sampler, params, reason",
    [
        ("approach", {"alpha": "9**9**9**9"}, "power"),
        ("approach", {"beta": "1" * 60}, "exceeds 1e+06"),
        ("approach", {"alpha": "1e400"}, "exceeds 1e+06"),
        ("approach", {"alpha": "(" * 20 + "1" + ")" * 20}, "parentheses nested deeper than 16"),
        ("antipodal", {"alpha": "١"}, "not allowed"),
        ("antipodal", {"s_min": "nan"}, "not a finite number"),
        ("antipodal", {"alpha": "inf"}, "not a finite number"),
        ("zhou", {"spacing": "1/0"}, "division by zero"),
        ("zhou", {"spacing": ""}, "empty value"),
        ("approach", {"alpha": "__import__('os')"}, "not allowed"),
        ("approach", {"alpha": 1e300}, "exceeds 1e+06"),
        ("approach", {"s_min": 0}, "has no parameter(s) ['s_min']"),
    ],
)
def test_bad_values_are_422_with_the_reason_before_the_reference_lookup(api, sampler, params, reason):
    r = api.post("/v1/evaluations", json=_evaluation(params, sampler))
    assert r.status_code == 422, r.text
    assert reason in _reasons(r)


@pytest.mark.parametrize("params", [{"alpha": "pi/6", "beta": "0"}, {"alpha": "-pi/4+pi/2"}, {"alpha": 1.5}])
def test_good_values_pass_on_to_the_reference_lookup(api, params):
    r = api.post("/v1/evaluations", json=_evaluation(params))
    assert r.status_code == 404 and "unknown reference job" in r.json()["detail"], r.text


def test_sigterm_still_stops_the_controller(controller, api):
    for _ in range(3):
        assert api.post("/v1/evaluations", json=_evaluation({"alpha": TOWER})).status_code == 422
    controller.proc.send_signal(signal.SIGTERM)
    assert controller.proc.wait(30) in (0, -signal.SIGTERM)  # it ended by the SIGTERM: no SIGKILL needed
