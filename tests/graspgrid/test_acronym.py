"""ACRONYM grasp files: reading them, and `graspgrid simulate --poses FILE.h5`."""

import json
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest
import trimesh

from cli.main import main
from graspgrid.errors import SpecError
from graspgrid.io.acronym import acronym_mesh_path, read_acronym
from graspgrid.io.poses_io import load_poses
from graspgrid.objects.catalog import builtin_box
from tests.graspgrid.simulation.conftest import BOX_ACROSS_5CM, TCP_Z, hand_pose, rot_y

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "acronym"
SHARED_H5 = SHARED / "Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5"


def write_acronym(path: Path, T: np.ndarray, *, mesh_file="meshes/Box/box.ply", scale=1.0, density=300.0, friction=0.8):
    with h5py.File(path, "w") as f:
        f["grasps/transforms"] = T
        f["grasps/qualities/flex/object_in_gripper"] = np.array([1, 0][: len(T)], np.int64)
        f["grasps/qualities/flex/object_motion_during_shaking_linear"] = np.arange(len(T), dtype=float)
        f["object/file"] = mesh_file
        f["object/scale"] = scale
        f["object/density"] = density
        f["object/friction"] = friction
        f["object/com"] = np.zeros(3)
        f["gripper/type"] = "panda"


@pytest.fixture
def box_grasps():
    # held across the 5 cm side; and tilted 45° with the pads off the box (nothing held)
    return np.stack([hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z]), hand_pose(rot_y(45) @ BOX_ACROSS_5CM, [0, 0, 0.1376])])


def test_read_acronym_file(tmp_path, box_grasps):
    write_acronym(tmp_path / "g.h5", box_grasps)
    rec = read_acronym(tmp_path / "g.h5")
    assert len(rec) == 2 and np.array_equal(rec.transforms, box_grasps)
    assert rec.success.tolist() == [True, False]
    assert rec.flex["object_motion_during_shaking_linear"].tolist() == [0.0, 1.0]
    assert (rec.scale, rec.density, rec.friction, rec.mesh_file) == (1.0, 300.0, 0.8, "meshes/Box/box.ply")
    assert np.array_equal(load_poses(tmp_path / "g.h5"), box_grasps)


def test_not_an_acronym_file(tmp_path):
    with h5py.File(tmp_path / "x.h5", "w") as f:
        f["something"] = np.zeros(3)
    with pytest.raises(SpecError, match="grasps/transforms"):
        read_acronym(tmp_path / "x.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(SpecError, match="HDF5"):
        read_acronym(tmp_path / "junk.h5")


def test_simulate_acronym_file(tmp_path, capsys, monkeypatch, box_grasps):
    """The file's mesh (found under the h5's directory), density and friction are used; the command line overrides them."""
    monkeypatch.setenv("GRASPGRID_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "meshes" / "Box").mkdir(parents=True)
    (tmp_path / "meshes" / "Box" / "box.ply").write_bytes(trimesh.exchange.ply.export_ply(builtin_box(), encoding="binary"))
    (tmp_path / "grasps").mkdir()
    h5 = tmp_path / "grasps" / "box.h5"
    write_acronym(h5, box_grasps)
    assert acronym_mesh_path(read_acronym(h5)) == tmp_path / "meshes" / "Box" / "box.ply"
    out = tmp_path / "out.parquet"
    assert main(["simulate", "--poses", str(h5), "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["poses"] == 2 and summary["succeeded"] == 1
    t = pq.read_table(out)
    assert t.column("object_in_gripper").to_pylist() == [True, False]
    spec = json.loads(t.schema.metadata[b"graspgrid.simulation_spec"])
    assert (spec["density"], spec["friction"]) == (300.0, 0.8)
    assert (
        main(["simulate", "--object", "builtin:box", "--poses", str(h5), "--out", str(out), "--density", "200", "--friction", "0.5"]) == 0
    )
    spec = json.loads(pq.read_table(out).schema.metadata[b"graspgrid.simulation_spec"])
    assert (spec["density"], spec["friction"]) == (200.0, 0.5)


def test_simulate_without_object_needs_acronym(tmp_path, box_grasps):
    np.save(tmp_path / "p.npy", box_grasps)
    assert main(["simulate", "--poses", str(tmp_path / "p.npy"), "--out", str(tmp_path / "o.parquet")]) == 2


@pytest.mark.skipif(not SHARED_H5.is_file(), reason=f"the ACRONYM example is not at {SHARED_H5}")
def test_shared_acronym_example():
    rec = read_acronym(SHARED_H5)
    assert rec.transforms.shape == (2000, 4, 4)
    assert rec.success.mean() == pytest.approx(0.7795)
    assert (rec.density, rec.friction) == (150.0, 1.0) and rec.scale == pytest.approx(0.0097003767)
    assert acronym_mesh_path(rec).name == "99cf659ae2fe4b87b72437fd995483b.obj"
    assert np.allclose(rec.transforms[:, 3], [0, 0, 0, 1])
