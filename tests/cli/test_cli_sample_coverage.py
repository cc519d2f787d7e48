"""`graspgrid sample` and `graspgrid coverage` (one real subprocess, the rest in-process); the shared pose loader."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from graspgrid.errors import SpecError
from graspgrid.io.poses_io import load_pose_set, load_poses, write_samples

GRASPGRID = [sys.executable, "-m", "cli.main"]


def _run(*args):
    return subprocess.run([*GRASPGRID, *args], capture_output=True, text=True)


class _Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def _main(capsys, *args):
    """The CLI in-process (imports once; the subprocess path is covered by the first test)."""
    from cli.main import main

    capsys.readouterr()
    rc = main(list(args))
    out = capsys.readouterr()
    return _Result(rc, out.out, out.err)


def test_sample_writes_npy_and_parquet_with_the_same_poses(tmp_path, capsys):
    a, b = tmp_path / "s.npy", tmp_path / "s.parquet"
    for run, out in ((_run, a), (lambda *x: _main(capsys, *x), b)):
        r = run(
            "sample",
            "--object",
            "builtin:box",
            "--sampler",
            "antipodal",
            "--param",
            "alpha=pi/6",
            "--param",
            "s_min=0",
            "--n",
            "40",
            "--seed",
            "9",
            "--out",
            str(out),
        )
        assert r.returncode == 0, r.stderr
        summary = json.loads(r.stdout.strip().splitlines()[-1])
        assert summary["n"] == 40 and summary["params"]["alpha"] == pytest.approx(np.pi / 6)
    T = np.load(a)
    assert T.shape == (40, 4, 4)
    np.testing.assert_allclose(load_poses(b), T, atol=1e-12)
    table = pq.read_table(b)
    assert set(table.column("grasp_id").to_pylist()) == {-1}
    assert set(table.column("outcome").to_pylist()) == {"feasible"}
    meta = json.loads(table.schema.metadata[b"graspgrid.sampler"])
    assert meta["sampler"] == "antipodal" and meta["seed"] == 9


def test_sample_errors_are_clear(tmp_path, capsys):
    r = _main(
        capsys,
        "sample",
        "--object",
        "builtin:box",
        "--sampler",
        "approach",
        "--param",
        "alpha=7",
        "--n",
        "5",
        "--out",
        str(tmp_path / "x.npy"),
    )
    assert r.returncode == 2 and "alpha" in r.stderr
    r = _main(
        capsys,
        "sample",
        "--object",
        "builtin:box",
        "--sampler",
        "uniform",
        "--n",
        "50",
        "--max-attempts",
        "10",
        "--out",
        str(tmp_path / "x.npy"),
    )
    assert r.returncode == 2 and "attempts" in r.stderr
    r = _main(capsys, "sample", "--object", "builtin:box", "--sampler", "uniform", "--n", "5", "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2 and ".npy or .parquet" in r.stderr
    r = _main(
        capsys,
        "sample",
        "--object",
        "builtin:box",
        "--sampler",
        "uniform",
        "--n",
        "5",
        "--gripper",
        "no_such_gripper",
        "--out",
        str(tmp_path / "x.npy"),
    )
    assert r.returncode == 2 and "unknown gripper 'no_such_gripper'" in r.stderr


def test_coverage_of_the_reference_by_itself_is_complete(tmp_path, capsys):
    ref = tmp_path / "ref"
    r = _main(capsys, "filter", "--object", "builtin:box", "--step", "0.02", "--level", "0", "--all", "--out", str(ref))
    assert r.returncode == 0, r.stderr
    from graspgrid.scoring.reference import load_reference

    R = load_reference(ref)
    assert R.labels == "feasible" and len(R) == R.feasible > 0
    samples = tmp_path / "self.parquet"
    write_samples(samples, R.positions, R.quats, {"sampler": "self"})
    r = _main(
        capsys,
        "coverage",
        "--reference",
        str(ref),
        "--samples",
        str(samples),
        "--eps",
        "0",
        "1mm",
        "0.5",
        "--robust-eps",
        "20mm",
        "--gamma",
        "0.01",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["cov1"] == {"0": 1.0, "0.00872665": 1.0, "0.5": 1.0}  # 1mm under the paper's omega (pi/360 rad)
    assert out["cov2"] == 1.0 and out["cov3"] == 1.0 and out["grid_precision"] == 1.0
    assert out["cell_coverage"] == 1.0 and out["assignment_coverage"] == 1.0 and out["max_nearest_distance"] == 0.0
    assert out["precision"] is None and out["reference_labels"] == "feasible"
    assert out["robust"]["size"] > 0 and out["robust"]["coverage"]["0"] == 1.0 and out["robust"]["cov2"] == 1.0
    # --eps repeated and --eps with several values mean the same; --omega graspgrid-v1: 1mm = pi/180 rad
    r = _main(
        capsys,
        "coverage",
        "--reference",
        str(ref),
        "--samples",
        str(samples),
        "--eps",
        "0",
        "--eps",
        "1mm",
        "0.5",
        "--omega",
        "graspgrid-v1",
    )
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["cov1"] == {"0": 1.0, "0.0174533": 1.0, "0.5": 1.0} and out["omega"] == pytest.approx(17.4532925)
    r = _main(capsys, "coverage", "--reference", str(ref), "--samples", str(samples), "--omega", "sideways")
    assert r.returncode == 2 and "omega" in r.stderr
    r = _main(capsys, "coverage", "--reference", str(ref), "--samples", str(samples), "--eps", "ten")
    assert r.returncode == 2 and "ε" in r.stderr


def test_load_pose_set_reads_simulation_labels(tmp_path):
    import pyarrow as pa

    p = np.zeros((3, 3))
    q = np.tile([1.0, 0, 0, 0], (3, 1))
    path = write_samples(tmp_path / "a.parquet", p, q)
    t = pq.read_table(path)
    i = t.schema.get_field_index("object_in_gripper")
    t = t.set_column(i, t.schema.field(i), pa.array([True, False, True]))
    pq.write_table(t, tmp_path / "b.parquet")
    _, _, success = load_pose_set(tmp_path / "b.parquet")
    np.testing.assert_array_equal(success, [True, False, True])
    assert load_pose_set(path)[2] is None
    with pytest.raises(SpecError):
        load_poses(tmp_path / "a.txt")
    bad = tmp_path / "bad.npy"
    np.save(bad, np.ones((2, 4, 4)))
    with pytest.raises(SpecError, match="rotation"):
        load_poses(bad)
