"""graspgrid.io.export: ACRONYM h5 / GraspGen JSON / npz files of simulated chunk files, read back and checked
against the chunk rows; the ACRONYM layout against a real ACRONYM file; selection, streaming, atomicity."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pyarrow.dataset as ds
import pytest

import graspgrid.io.export as export_mod
from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.io.acronym import read_acronym
from graspgrid.io.export import MOTION_FIELDS, ExportExistsError, ExportObject, ExportOptions, export_grasps
from graspgrid.objects.catalog import resolve_object
from graspgrid.pipeline import ChunkProcessor
from graspgrid.simulation.spec import SimulationSpec

GRID = GridSpec(step=0.02, so3_level=0, chunk_size=500)
SIM = SimulationSpec().to_dict()
ACRONYM_REF = Path(__file__).resolve().parents[3] / "shared/data/acronym" / "Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5"


@pytest.fixture(scope="module")
def box():
    return resolve_object("builtin:box")


@pytest.fixture(scope="module")
def simulated(box, tmp_path_factory):
    """Four simulated chunk files of the box (2 cm / L = 0, 500 ids a chunk) as a dataset, and its rows."""
    root = tmp_path_factory.mktemp("chunks")
    p = ChunkProcessor(box, GRID, sim_spec=SimulationSpec(), sim_cache_dir=tmp_path_factory.mktemp("coacd"))
    for k in range(4):
        p.process(k, root)
    p.close()
    d = ds.dataset(root, format="parquet", partitioning="hive")
    rows = d.to_table().sort_by("grasp_id").to_pydict()
    assert len(rows["grasp_id"]) > 100 and 0 < sum(rows["object_in_gripper"]) < len(rows["grasp_id"])
    return d, rows


@pytest.fixture(scope="module")
def filtered(box, tmp_path_factory):
    root = tmp_path_factory.mktemp("filtered")
    ChunkProcessor(box, GRID).process(0, root)
    return ds.dataset(root, format="parquet", partitioning="hive")


def _export(dataset, box, fmt, out, sim=SIM, **opts):
    return export_grasps(
        dataset,
        fmt,
        out,
        ExportObject.from_object(box, sim),
        simulation_spec=sim,
        grid_spec=GRID.to_dict(),
        job_id="0" * 32,
        options=ExportOptions(**opts),
    )


def _h5(path) -> dict:
    with h5py.File(path, "r") as f:
        q = f["grasps/qualities/graspgrid_mujoco"]
        return {
            "transforms": f["grasps/transforms"][()],
            "ids": f["grasps/grasp_ids"][()],
            "labels": q["object_in_gripper"][()],
            "final_opening": q["final_opening"][()],
            "motions": np.stack([q[m][()] for m in MOTION_FIELDS], axis=1),
            "attrs": dict(f.attrs),
            "flex": "grasps/qualities/flex" in f,
        }


def test_acronym_file_holds_the_chunk_rows(simulated, box, tmp_path):
    d, rows = simulated
    s = _export(d, box, "acronym", tmp_path / "g.h5")
    h = _h5(tmp_path / "g.h5")
    want_T = poses_to_matrices(
        np.stack([rows[c] for c in ("position_x", "position_y", "position_z")], 1),
        np.stack([rows[c] for c in ("quat_w", "quat_x", "quat_y", "quat_z")], 1),
    )
    assert s.rows == len(rows["grasp_id"]) and s.successes == sum(rows["object_in_gripper"])
    np.testing.assert_array_equal(h["ids"], rows["grasp_id"])
    np.testing.assert_array_equal(h["transforms"], want_T)  # bit for bit: what the simulator was fed
    np.testing.assert_array_equal(h["labels"], np.asarray(rows["object_in_gripper"], int))
    np.testing.assert_array_equal(h["final_opening"], np.asarray(rows["final_opening"], float))
    for i, m in enumerate(MOTION_FIELDS):
        np.testing.assert_array_equal(h["motions"][:, i], np.asarray(rows[m], float))
    assert h["attrs"]["simulation_spec_hash"] == SimulationSpec().content_hash() == s.sim_hash
    assert json.loads(h["attrs"]["simulation_spec"]) == SIM and h["flex"] and s.flex_alias
    rec = read_acronym(tmp_path / "g.h5")  # graspgrid's own ACRONYM reader, through the flex alias
    np.testing.assert_array_equal(rec.success, np.asarray(rows["object_in_gripper"], bool))
    assert rec.density == 150.0 and rec.friction == 1.0 and rec.scale == 1.0
    assert rec.mass == pytest.approx(150.0 * 0.05 * 0.05 * 0.10, rel=1e-6)
    assert rec.mesh_file == f"objects/{box.object_id}.ply"


@pytest.mark.skipif(not ACRONYM_REF.is_file(), reason=f"ACRONYM example file not present ({ACRONYM_REF})")
def test_acronym_layout_matches_a_real_acronym_file(simulated, box, tmp_path):
    _export(simulated[0], box, "acronym", tmp_path / "g.h5")
    layout = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            layout[name] = (obj.dtype.kind, obj.shape[1:] if obj.ndim else None, obj.ndim)

    with h5py.File(ACRONYM_REF, "r") as ref, h5py.File(tmp_path / "g.h5", "r") as ours:
        ref.visititems(visit)
        want, layout = layout, {}
        ours.visititems(visit)
        for name in ("grasps/transforms", "grasps/qualities/flex/object_in_gripper"):  # via the hard link too
            assert ours[name].shape[0] == ours["grasps/transforms"].shape[0]
    for name, (kind, tail, ndim) in want.items():
        assert name in layout or name.replace("/flex/", "/graspgrid_mujoco/") in layout, name
        got = layout.get(name) or layout[name.replace("/flex/", "/graspgrid_mujoco/")]
        assert got == (kind, tail, ndim), (name, got, (kind, tail, ndim))


def test_graspgen_and_npz_carry_the_same_grasps(simulated, box, tmp_path):
    d, _ = simulated
    _export(d, box, "acronym", tmp_path / "g.h5")
    _export(d, box, "graspgen", tmp_path / "g.json")
    _export(d, box, "npz", tmp_path / "g.npz")
    h = _h5(tmp_path / "g.h5")
    g = json.loads((tmp_path / "g.json").read_text())
    grasps = np.array(g["grasps"]["transforms"])
    mask = np.array(g["grasps"]["object_in_gripper"])  # GraspGen's own loading snippet: a boolean mask
    assert mask.dtype == bool and g["object"] == {"file": f"objects/{box.object_id}.ply", "scale": 1.0}
    np.testing.assert_array_equal(grasps, h["transforms"])
    np.testing.assert_array_equal(grasps[mask], h["transforms"][h["labels"] == 1])
    np.testing.assert_array_equal(np.array(g["grasps"]["final_opening"], float), h["final_opening"])
    assert g["graspgrid"]["simulation_spec_hash"] == SimulationSpec().content_hash()
    z = np.load(tmp_path / "g.npz", allow_pickle=False)
    for key, want in (
        ("transforms", h["transforms"]),
        ("labels", h["labels"]),
        ("ids", h["ids"]),
        ("motions", h["motions"]),
        ("final_opening", h["final_opening"]),
    ):
        np.testing.assert_array_equal(z[key], want)
    meta = json.loads(str(z["meta"]))
    assert meta["motions_columns"] == list(MOTION_FIELDS) and meta["simulation_spec_hash"] == h["attrs"]["simulation_spec_hash"]


def test_successes_only(simulated, box, tmp_path):
    d, rows = simulated
    s = _export(d, box, "npz", tmp_path / "s.npz", successes_only=True)
    z = np.load(tmp_path / "s.npz")
    held = [i for i, (ok, st) in enumerate(zip(rows["object_in_gripper"], rows["sim_status"])) if ok and st == "ok"]
    assert s.rows == s.successes == len(held) > 0
    np.testing.assert_array_equal(z["ids"], np.asarray(rows["grasp_id"])[held])
    assert (z["labels"] == 1).all() and (z["sim_status"] == 1).all()


def test_subsample_is_deterministic_and_streams_across_batches(simulated, box, tmp_path, monkeypatch):
    d, rows = simulated
    a = _export(d, box, "npz", tmp_path / "a.npz", max_grasps=25, seed=7)
    monkeypatch.setattr(export_mod, "BATCH_ROWS", 7)  # many record batches per chunk file
    b = _export(d, box, "acronym", tmp_path / "b.h5", max_grasps=25, seed=7)
    c = _export(d, box, "npz", tmp_path / "c.npz", max_grasps=25, seed=8)
    ids_a, ids_c = np.load(tmp_path / "a.npz")["ids"], np.load(tmp_path / "c.npz")["ids"]
    h = _h5(tmp_path / "b.h5")
    assert a.rows == b.rows == c.rows == 25 and a.eligible == len(rows["grasp_id"])
    np.testing.assert_array_equal(ids_a, h["ids"])  # same seed, same grasps, whatever the batching
    assert set(ids_a) <= set(rows["grasp_id"]) and list(ids_a) == sorted(set(ids_a))
    assert set(ids_a) != set(ids_c)
    idx = {g: i for i, g in enumerate(rows["grasp_id"])}
    np.testing.assert_array_equal(h["labels"], [int(rows["object_in_gripper"][idx[g]]) for g in h["ids"]])
    full = _export(d, box, "npz", tmp_path / "full.npz", max_grasps=10**6)
    assert full.rows == len(rows["grasp_id"])


def test_unsimulated_poses(filtered, box, tmp_path):
    with pytest.raises(SpecError, match="not simulated"):
        _export(filtered, box, "acronym", tmp_path / "x.h5", sim=None)
    with pytest.raises(SpecError, match="no successes"):
        _export(filtered, box, "acronym", tmp_path / "x.h5", sim=None, successes_only=True, include_unsimulated=True)
    with pytest.raises(SpecError, match="boolean mask"):
        _export(filtered, box, "graspgen", tmp_path / "x.json", sim=None, include_unsimulated=True)
    s = _export(filtered, box, "acronym", tmp_path / "u.h5", sim=None, include_unsimulated=True)
    h = _h5(tmp_path / "u.h5")
    assert s.rows == s.unsimulated == filtered.count_rows() > 0 and s.sim_hash is None
    assert (h["labels"] == -1).all() and np.isnan(h["motions"]).all()
    assert not h["flex"] and not s.flex_alias  # ACRONYM tools would read -1 as a success
    assert not list(tmp_path.glob("x.*")) and not list(tmp_path.glob(".*"))


def test_existing_output_refused_and_failed_export_leaves_nothing(simulated, box, tmp_path):
    d, _ = simulated
    out = tmp_path / "g.h5"
    out.write_bytes(b"old")
    with pytest.raises(ExportExistsError):
        _export(d, box, "acronym", out)
    assert out.read_bytes() == b"old"
    for fmt in ("acronym", "graspgen", "npz"):

        def boom(done, total, rows):
            if done == 2:
                raise KeyboardInterrupt  # an interrupted export, half way

        with pytest.raises(KeyboardInterrupt):
            export_grasps(
                d,
                fmt,
                out,
                ExportObject.from_object(box, SIM),
                simulation_spec=SIM,
                grid_spec=GRID.to_dict(),
                overwrite=True,
                progress=boom,
            )
        assert out.read_bytes() == b"old"  # untouched, and no temporaries or spools left
        assert sorted(p.name for p in tmp_path.iterdir()) == ["g.h5"]


def test_bad_options():
    with pytest.raises(SpecError):
        ExportOptions(max_grasps=0)
    with pytest.raises(SpecError):
        ExportOptions(quality_source="../x")
    with pytest.raises(SpecError, match="unknown export format"):
        export_grasps(None, "csv", "/nonexistent/x", None, simulation_spec=SIM, grid_spec=GRID.to_dict())


def test_a_job_with_no_chunks_exports_valid_empty_files(box, tmp_path):
    import pyarrow.fs as pafs

    empty = export_mod.chunk_dataset(pafs.LocalFileSystem(), [])
    for fmt, name in (("acronym", "e.h5"), ("graspgen", "e.json"), ("npz", "e.npz")):
        assert _export(empty, box, fmt, tmp_path / name).rows == 0
    with h5py.File(tmp_path / "e.h5", "r") as f:
        assert f["grasps/transforms"].shape == (0, 4, 4)
    assert json.loads((tmp_path / "e.json").read_text())["grasps"]["transforms"] == []
    assert np.load(tmp_path / "e.npz")["transforms"].shape == (0, 4, 4)
