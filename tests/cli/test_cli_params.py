"""--param values go through graspgrid.samplers.params: a bad one exits 2 with the reason, before any other work."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

GRASPGRID = [sys.executable, "-m", "cli.main"]


def _run(*args, timeout=120):
    return subprocess.run([*GRASPGRID, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize(
    "value, reason",
    [
        ("pi*9**9**9", "'**' (power) is not allowed"),
        ("1e400", "exceeds 1e+06"),
        ("nan", "not a finite number"),
        ("١", "not allowed"),
        ("1/0", "division by zero"),
        ("", "empty value"),
    ],
)
def test_sample_rejects_bad_values_with_exit_2(tmp_path, value, reason):
    out = tmp_path / "s.npy"
    r = _run(
        "sample",
        "--object",
        "builtin:box",
        "--sampler",
        "approach",
        "--param",
        f"alpha={value}",
        "--n",
        "10",
        "--out",
        str(out),
        timeout=60,
    )  # an exponent tower would never return
    assert r.returncode == 2, r.stderr
    assert "graspgrid sample: error: parameter 'alpha': " in r.stderr and reason in r.stderr
    assert not out.exists()


def test_evaluate_rejects_bad_values_before_opening_the_ledger(tmp_path):
    r = _run(
        "evaluate",
        "--job",
        "0" * 32,
        "--sampler",
        "antipodal",
        "--param",
        "alpha=pi*9**9**9",
        "--n",
        "10",
        "--store",
        str(tmp_path / "nowhere"),
        timeout=60,
    )
    assert r.returncode == 2 and "parameter 'alpha': '**' (power) is not allowed" in r.stderr, r.stderr


def test_sample_reads_expressions(tmp_path):
    out = tmp_path / "s.npy"
    r = _run(
        "sample",
        "--object",
        "builtin:box",
        "--sampler",
        "approach",
        "--param",
        "alpha=pi/4-pi/8",
        "--param",
        "beta=-pi/4+pi/4",
        "--n",
        "20",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["params"] == {"alpha": np.pi / 4 - np.pi / 8, "beta": 0.0, "qmc": "none"}
    assert np.load(out).shape == (20, 4, 4)
