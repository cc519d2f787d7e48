"""The graspgrid console script, run as a real subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
import pytest

GRASPGRID = [sys.executable, "-m", "cli.main"]


def _run(*args, cwd=None):
    return subprocess.run([*GRASPGRID, *args], capture_output=True, text=True, cwd=cwd)


def test_so3_writes_the_grid(tmp_path):
    out = tmp_path / "so3.npy"
    r = _run("so3", "--level", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    q = np.load(out)
    assert q.shape == (4608, 4) and q.dtype == np.float64


def test_filter_chunks_and_counts(tmp_path):
    r = _run(
        "filter",
        "--object",
        "builtin:box",
        "--step",
        "0.02",
        "--level",
        "1",
        "--chunk-size",
        "3000",
        "--chunk",
        "0",
        "--chunk",
        "2:4",
        "--out",
        str(tmp_path),
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["chunks"] == 3 and summary["poses"] == 9000
    assert sum(summary["counts"].values()) == 9000 and summary["counts"]["feasible"] > 0
    files = sorted(Path(tmp_path).rglob("chunk-*.parquet"))
    assert [f.name for f in files] == ["chunk-00000000.parquet", "chunk-00000002.parquet", "chunk-00000003.parquet"]
    assert ds.dataset(tmp_path, partitioning="hive").count_rows() == summary["counts"]["feasible"]


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_filter_errors_are_clear(tmp_path):
    r = _run("filter", "--object", str(tmp_path / "missing.obj"), "--chunk", "0", "--out", str(tmp_path))
    assert r.returncode == 2 and "no such file" in r.stderr
    r = _run("filter", "--object", "builtin:box", "--step", "0.02", "--level", "0", "--chunk", "99999", "--out", str(tmp_path))
    assert r.returncode == 2 and "out of range" in r.stderr
    r = _run("filter", "--object", "builtin:box", "--step", "5", "--chunk", "0", "--out", str(tmp_path))
    assert r.returncode == 2 and "step" in r.stderr
    (tmp_path / "empty.stl").write_bytes(b"")
    r = _run("filter", "--object", str(tmp_path / "empty.stl"), "--chunk", "0", "--out", str(tmp_path))
    assert r.returncode == 2 and "empty" in r.stderr


def test_grid_size_reports_the_plan():
    r = _run("grid-size", "--object", "builtin:box", "--step", "0.01", "--level", "1")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["orientations"] == 576 and d["poses"] > 576


def test_filter_runs_on_a_ycb_mesh(ycb_path, tmp_path):
    r = _run(
        "filter",
        "--object",
        str(ycb_path("025_mug")),
        "--step",
        "0.005",
        "--level",
        "3",
        "--chunk",
        "4000",
        "--chunk-size",
        "20000",
        "--out",
        str(tmp_path),
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["object"] == "025_mug" and d["poses"] == 20000


def _entry(code: str) -> subprocess.CompletedProcess:
    """Run the console script's entry point, ``cli.entry.main``, in a fresh interpreter after ``code``."""
    return subprocess.run(
        [
            sys.executable,
            "-c",
            f"import sys; {code}; import cli.entry; sys.exit(cli.entry.main(sys.argv[1:]))",
            "grid-size",
            "--object",
            "builtin:box",
        ],
        capture_output=True,
        text=True,
    )


def test_console_script_entry_runs_the_command():
    r = _entry("pass")
    assert r.returncode == 0, r.stderr
    assert "poses" in r.stdout


def test_console_script_without_the_service_extra_names_it():
    r = _entry("sys.modules['rich'] = None")  # as if rich were not installed: the import fails
    assert r.returncode == 2
    assert "[service]" in r.stderr and "'rich'" in r.stderr
    assert "Traceback" not in r.stderr


def test_console_script_reraises_other_missing_modules():
    r = _entry("sys.modules['graspgrid.planner'] = None")  # a bug, not a missing extra: the traceback stays
    assert r.returncode == 1 and "ModuleNotFoundError" in r.stderr
