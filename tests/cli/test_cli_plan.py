"""``graspgrid plan``: the exact size of ``graspgrid grid-size``, estimates from a real sample, bad input exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

GRASPGRID = [sys.executable, "-m", "cli.main"]
GRID = ["--step", "0.04", "--level", "1", "--chunk-size", "4096"]


def _run(*args):
    return subprocess.run([*GRASPGRID, *args], capture_output=True, text=True)


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_plan_prints_the_exact_size_and_estimates():
    r = _run("plan", *GRID, "--budget-s", "2", "--cores", "1,4", "-q")
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout.strip().splitlines()[-1])
    size = json.loads(_run("grid-size", "--object", "builtin:box", *GRID).stdout.strip().splitlines()[-1])
    assert (plan["poses"], plan["chunks"], plan["grid_hash"]) == (size["poses"], size["chunks"], size["grid_hash"])
    assert plan["feasible"]["lo95"] <= plan["feasible"]["estimate"] <= plan["feasible"]["hi95"] <= plan["poses"]
    assert plan["held"]["estimate"] <= plan["feasible"]["estimate"] and set(plan["wall_s"]) == {"1", "4"}
    assert plan["wall_s"]["4"] < plan["wall_s"]["1"] and plan["sample"]["simulated"] == plan["sample"]["feasible"]


def test_bad_budget_and_cores_exit_2_naming_the_option():
    for args, needle in ((["--budget-s", "0"], "budget_s"), (["--cores", "0"], "cores"), (["--cores", "two"], "--cores")):
        r = _run("plan", *GRID, *args)
        assert r.returncode == 2 and needle in r.stderr, (args, r.stderr)
        assert r.stdout == ""
