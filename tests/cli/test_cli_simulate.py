"""`graspgrid simulate`: the poses form and the fill-chunk-files form."""

import json

import numpy as np
import pyarrow.parquet as pq

from cli.main import main
from graspgrid.io.chunkio import read_chunk
from graspgrid.simulation.spec import SimulationSpec
from tests.graspgrid.simulation.conftest import BOX_ACROSS_5CM, TCP_Z, hand_pose, rot_y


def test_simulate_poses_file(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GRASPGRID_CACHE_DIR", str(tmp_path / "cache"))
    T = np.stack([hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z]), hand_pose(rot_y(45) @ BOX_ACROSS_5CM, [0, 0, 0.1376])])
    np.save(tmp_path / "p.npy", T)
    out = tmp_path / "out.parquet"
    rc = main(["simulate", "--object", "builtin:box", "--poses", str(tmp_path / "p.npy"), "--out", str(out), "--threads", "2"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["poses"] == 2 and summary["succeeded"] == 1
    t = pq.read_table(out)
    assert t.column("object_in_gripper").to_pylist() == [True, False]
    assert t.column("pose_index").to_pylist() == [0, 1]
    assert np.allclose(t.column("position_z").to_numpy(), T[:, 2, 3])
    meta = json.loads(t.schema.metadata[b"graspgrid.simulation_spec"])
    assert meta == SimulationSpec().to_dict()


def test_simulate_fills_filtered_chunks(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GRASPGRID_CACHE_DIR", str(tmp_path / "cache"))
    res = tmp_path / "res"
    assert (
        main(
            [
                "filter",
                "--object",
                "builtin:box",
                "--step",
                "0.02",
                "--level",
                "0",
                "--chunk-size",
                "500",
                "--chunk",
                "0:2",
                "--out",
                str(res),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["simulate", "--object", "builtin:box", "--chunks", str(res), "--timestep", "0.0025"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["files"] == 2 and summary["poses"] > 0
    for f in sorted(res.rglob("chunk-*.parquet")):
        table, meta = read_chunk(f)
        assert meta.simulation_spec["timestep"] == 0.0025
        assert table.column("sim_status").null_count == 0


def test_bad_inputs_exit_2(tmp_path, capsys):
    np.save(tmp_path / "bad.npy", np.zeros((3, 3, 3)))
    assert main(["simulate", "--object", "builtin:box", "--poses", str(tmp_path / "bad.npy"), "--out", str(tmp_path / "o.parquet")]) == 2
    T = np.eye(4)[None].copy()
    T[0, :3, :3] *= 2  # not a rotation
    np.save(tmp_path / "scaled.npy", T)
    assert main(["simulate", "--object", "builtin:box", "--poses", str(tmp_path / "scaled.npy"), "--out", str(tmp_path / "o.parquet")]) == 2
    assert main(["simulate", "--object", "builtin:box", "--poses", str(tmp_path / "scaled.npy")]) == 2
    assert main(["simulate", "--object", "builtin:box", "--chunks", str(tmp_path / "missing")]) == 2
    assert "error" in capsys.readouterr().err


def test_simulate_poses_file_records_unstable_reasons(tmp_path, capsys, monkeypatch):
    """An extreme spec (a 0.1 m/s speed limit) makes the squeezed-out grasp unstable: its row says why."""
    monkeypatch.setenv("GRASPGRID_CACHE_DIR", str(tmp_path / "cache"))
    T = np.stack([hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z]), hand_pose(rot_y(45) @ BOX_ACROSS_5CM, [0, 0, 0.1376])])
    np.save(tmp_path / "p.npy", T)
    (tmp_path / "spec.json").write_text(json.dumps({**SimulationSpec().to_dict(), "max_linear_speed": 0.1}))
    out = tmp_path / "out.parquet"
    args = ["simulate", "--object", "builtin:box", "--poses", str(tmp_path / "p.npy"), "--out", str(out)]
    assert main([*args, "--spec", str(tmp_path / "spec.json")]) == 0
    t = pq.read_table(out)
    assert t.column("sim_status").to_pylist() == ["ok", "unstable"]
    reasons = t.column("sim_unstable_reason").to_pylist()
    assert reasons[0] is None and "runaway object speed" in reasons[1]
