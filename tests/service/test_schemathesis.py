"""Schemathesis over the OpenAPI schema of a live controller: no generated request gets a 5xx.

A dedicated controller (its own ledger and store) with a small job-size limit, so that
whatever jobs the fuzzer manages to submit are tiny. The real ``schemathesis`` CLI runs
against it over HTTP with the bearer token; the schema gives evaluation ``params`` the
parameter names and strings of at most 64 characters, so it generates parameter strings.
A hypothesis test then posts generated parameter strings (the grammar's expressions,
power towers, names, calls, attributes, unicode digits, any text) to ``POST /v1/evaluations``:
never a 5xx, and 422 with the reason exactly when :func:`graspgrid.samplers.sampler_params`
rejects the value (otherwise the unknown reference job's 404: parameters are parsed first).
"""

from __future__ import annotations

import re
import subprocess

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspgrid.errors import SpecError
from graspgrid.samplers import sampler_params
from tests.graspgrid.test_params import expressions, forbidden
from tests.ray_helpers import TOKEN, VENV_BIN, ControllerProcess

pytestmark = [pytest.mark.cluster, pytest.mark.slow]  # slow: in `make test-slow` (CI runs it), to keep `make test` near 5 min


@pytest.fixture(scope="module")
def fuzz_controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fuzz")
    c = ControllerProcess(
        tmp,
        ray_cluster.address,
        extra_env={"GRASPGRID_MAX_JOB_POSES": "20000", "GRASPGRID_MAX_BODY_BYTES": str(1 << 20), "GRASPGRID_MAX_EVALUATION_SAMPLES": "50"},
    ).start()
    c.tmp = tmp
    yield c
    c.stop()


def test_no_server_errors(fuzz_controller):
    exe = VENV_BIN / "schemathesis"
    r = subprocess.run(
        [
            str(exe),
            "run",
            f"{fuzz_controller.url}/openapi.json",
            "-H",
            f"Authorization: Bearer {TOKEN}",
            "--checks",
            "not_a_server_error",
            "--max-examples",
            "30",
            "--seed",
            "4",
            "--workers",
            "1",
            "--request-timeout",
            "30",
            "--suppress-health-check",
            "all",
            "--no-color",
        ],
        capture_output=True,
        text=True,
        timeout=400,
        cwd=fuzz_controller.tmp,  # its cache dir goes there
    )
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-6000:]
    m = re.search(r"(\d+) generated, (\d+) passed", out)
    assert m and int(m.group(2)) >= 200, out[-3000:]  # it really sent hundreds of requests
    log = fuzz_controller.log.read_text()
    assert "Traceback" not in log, log[-4000:]


param_strings = st.one_of(
    expressions.map(lambda e: e.text), forbidden, st.text(max_size=64), st.text(alphabet="0123456789.eE+-*/() piπ", max_size=64)
).filter(lambda t: len(t) <= 64)


@pytest.fixture(scope="module")
def fuzz_api(fuzz_controller):
    with httpx.Client(base_url=fuzz_controller.url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=10) as c:
        yield c


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(name=st.sampled_from(["alpha", "beta"]), text=param_strings)
def test_generated_parameter_strings_are_422_or_pass_validation(fuzz_api, name, text):
    """No 5xx; 422 naming the reason iff the core parser rejects the string; else the unknown reference's 404."""
    r = fuzz_api.post("/v1/evaluations", json={"reference_job_id": "f" * 32, "sampler": "approach", "params": {name: text}, "n": 10})
    try:
        sampler_params("approach", {name: text})
    except SpecError as e:
        assert r.status_code == 422, (text, r.text)
        assert str(e) in " | ".join(d["msg"] for d in r.json()["detail"]), (text, r.text)
    else:
        assert r.status_code == 404 and "unknown reference job" in r.json()["detail"], (text, r.text)
