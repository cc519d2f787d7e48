"""graspgrid.io.grasp_formats: every format's round trip (feasible poses of a builtin-box filter run, written and
read back equal to 1e-9, scores kept), the real projects' layouts written as they write them (graspgrid's exports,
GraspGen's Isaac YAML, Contact-GraspNet's pickled dict, graspnetAPI's rows, a real ACRONYM file), bad files
refused naming field and row, and one known grasp from each format drawn where the viewer draws our own pose."""

from __future__ import annotations

import io
import json
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest
import yaml
from scipy.spatial.transform import Rotation

from graspgrid.errors import GraspSetError, SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.geometry.transforms import matrices_to_poses, poses_to_matrices
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.io.export import ExportObject, ExportOptions, export_grasps
from graspgrid.io.grasp_formats import FORMATS, GraspSet, detect_format, read_grasp_set, write_grasp_set
from graspgrid.io.poses_io import table_poses
from graspgrid.io.viewer import _marker_mesh, grasp_payload
from graspgrid.objects.catalog import resolve_object
from graspgrid.pipeline import ChunkProcessor

PANDA = builtin_gripper("franka_panda")
ROBOTIQ = builtin_gripper("robotiq_2f85")
GRID = GridSpec(step=0.02, so3_level=0, chunk_size=500)
ACRONYM_REF = Path(__file__).resolve().parents[3] / "shared/data/acronym" / "Table_99cf659ae2fe4b87b72437fd995483b_0.009700376721042367.h5"
CAMERA = poses_to_matrices(np.array([0.1, -0.2, 0.6]), Rotation.from_euler("xyz", [2.5, 0.3, -0.7]).as_quat()[[3, 0, 1, 2]])


@pytest.fixture(scope="module")
def box():
    return resolve_object("builtin:box")


@pytest.fixture(scope="module")
def filtered(box, tmp_path_factory):
    """The feasible poses of chunk 0 of the box's 2 cm / L = 0 grid: the chunk dataset and (N,4,4) poses."""
    root = tmp_path_factory.mktemp("filtered")
    ChunkProcessor(box, GRID).process(0, root)
    d = ds.dataset(root, format="parquet", partitioning="hive")
    T = poses_to_matrices(*table_poses(d.to_table().sort_by("grasp_id")))
    assert len(T) > 50
    return d, T


def _scores(n: int) -> np.ndarray:
    return np.random.default_rng(3).random(n)


@pytest.mark.parametrize("gripper", [PANDA, ROBOTIQ], ids=lambda g: g.name)
@pytest.mark.parametrize("with_scores", [True, False], ids=["scores", "no-scores"])
@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip(filtered, fmt, with_scores, gripper):
    T = filtered[1]
    s = _scores(len(T)) if with_scores else None
    cam = CAMERA if fmt == "contact_graspnet" else None
    data = write_grasp_set(GraspSet(T, s, "ours", "box"), fmt, gripper=gripper, camera_to_object=cam)
    assert detect_format(data, None) == fmt
    gs = read_grasp_set(data, gripper=gripper, camera_to_object=cam, name="box")
    assert gs.format == fmt and gs.name == "box" and len(gs) == len(T)
    np.testing.assert_allclose(gs.poses, T, rtol=0, atol=1e-9)
    if fmt == "npy" or s is None:
        assert gs.scores is None
    else:
        np.testing.assert_allclose(gs.scores, s, rtol=0, atol=1e-12)
    assert gs.content_hash() == GraspSet(gs.poses.copy(), gs.scores, fmt, "other").content_hash()


def test_content_hash_sees_poses_and_scores(filtered):
    T = filtered[1]
    a = GraspSet(T, None, "npy", "")
    T2 = T.copy()
    T2[3, 0, 3] += 1e-12
    assert (
        len({a.content_hash(), GraspSet(T2, None, "npy", "").content_hash(), GraspSet(T, _scores(len(T)), "npy", "").content_hash()}) == 3
    )


def test_camera_frame_is_applied(filtered):
    """A set written in a camera frame reads back in the object frame, for a format with an optional camera too."""
    T = filtered[1]
    data = write_grasp_set(GraspSet(T, None, "", ""), "graspnet", gripper=PANDA, camera_to_object=CAMERA)
    np.testing.assert_allclose(read_grasp_set(data, gripper=PANDA, camera_to_object=CAMERA).poses, T, atol=1e-9)
    assert np.abs(read_grasp_set(data, gripper=PANDA).poses - T).max() > 0.05  # without it: camera frame, far off


# ------------------------------------------------------------------ the layouts the projects write


def test_graspgrid_exports_read_back(filtered, box, tmp_path):
    d, T = filtered
    for fmt, suffix in (("acronym", ".h5"), ("npz", ".npz")):
        out = tmp_path / f"x{suffix}"
        export_grasps(
            d, fmt, out, ExportObject.from_object(box, None), simulation_spec=None, grid_spec=GRID.to_dict(),
            options=ExportOptions(include_unsimulated=True),
        )  # fmt: skip
        gs = read_grasp_set(out.read_bytes(), gripper=PANDA)
        assert gs.format == {"acronym": "acronym_h5", "npz": "npz"}[fmt] and gs.scores is None
        np.testing.assert_allclose(gs.poses, T, atol=1e-12)


def test_graspgen_json_as_export_writes_it(filtered):
    T = filtered[1]
    doc = {"object": {"file": "objects/x.ply", "scale": 1.0}, "grasps": {"transforms": T.tolist(), "object_in_gripper": [True] * len(T)}}
    gs = read_grasp_set(json.dumps(doc).encode(), gripper=PANDA)
    assert gs.format == "graspgen" and gs.scores is None
    np.testing.assert_allclose(gs.poses, T, atol=1e-12)


def _isaac_yaml(T: np.ndarray, conf: np.ndarray) -> bytes:
    """As GraspGen's ``save_to_isaac_grasp_format`` writes: position, orientation {w, xyz}, confidence."""
    q = matrices_to_poses(T)[1]
    grasps = {
        f"grasp_{i}": {
            "confidence": float(c),
            "position": T[i, :3, 3].tolist(),
            "orientation": {"w": float(q[i, 0]), "xyz": q[i, 1:].tolist()},
        }
        for i, c in enumerate(conf)
    }
    return yaml.dump({"format": "isaac_grasp", "format_version": 1.0, "grasps": grasps}, default_flow_style=False, sort_keys=False).encode()


def test_graspgen_isaac_yaml(filtered):
    T = filtered[1]
    conf = _scores(len(T))
    data = _isaac_yaml(T, conf)
    assert detect_format(data, "out.yml") == "graspgen"
    gs = read_grasp_set(data, gripper=PANDA)
    np.testing.assert_allclose(gs.poses, T, atol=1e-9)
    np.testing.assert_array_equal(gs.scores, conf)


def test_graspgen_yaml_aliases_refused():
    text = b"format: isaac_grasp\ngrasps:\n  a: &g {confidence: 1, position: [0, 0, 0], orientation: {w: 1, xyz: [0, 0, 0]}}\n  b: *g\n"
    with pytest.raises(GraspSetError, match="aliases"):
        read_grasp_set(text, gripper=PANDA)


def test_contact_graspnet_pickled_dict(filtered):
    """inference.py's np.savez of dicts {segment: (N,4,4)} in the camera frame (a pickled object array)."""
    T = filtered[1]
    cam = np.linalg.inv(CAMERA) @ T  # panda frame == our franka_panda frame
    s = _scores(len(T))
    buf = io.BytesIO()
    np.savez(buf, pred_grasps_cam={1: cam[:20], 3: cam[20:]}, scores={1: s[:20], 3: s[20:]}, contact_pts={1: np.zeros((20, 3))})
    gs = read_grasp_set(buf.getvalue(), "contact_graspnet", gripper=PANDA, camera_to_object=CAMERA)
    np.testing.assert_allclose(gs.poses, T, atol=1e-9)
    np.testing.assert_allclose(gs.scores, s, atol=0)


def test_contact_graspnet_pickle_cannot_call_anything(tmp_path):
    class Evil:
        def __reduce__(self):
            return (Path.touch, (tmp_path / "pwned",))

    buf = io.BytesIO()
    np.savez(buf, pred_grasps_cam=np.array(Evil(), dtype=object))
    with pytest.raises(GraspSetError, match=r"pred_grasps_cam: .*not allowed"):
        read_grasp_set(buf.getvalue(), gripper=PANDA, camera_to_object=np.eye(4))
    assert not (tmp_path / "pwned").exists()


def test_contact_graspnet_needs_the_camera(filtered):
    data = write_grasp_set(GraspSet(filtered[1], None, "", ""), "contact_graspnet", gripper=PANDA, camera_to_object=CAMERA)
    with pytest.raises(GraspSetError, match="camera_to_object") as e:
        read_grasp_set(data, gripper=PANDA)
    assert e.value.field == "camera_to_object" and e.value.row is None
    bad = CAMERA.copy()
    bad[:3, 0] *= -1  # a reflection
    with pytest.raises(GraspSetError, match="camera_to_object: rotation matrix is not orthonormal"):
        read_grasp_set(data, gripper=PANDA, camera_to_object=bad)


def test_graspnet_rows_by_graspnetapi_convention():
    """One GraspGroup row made by hand: approach +x, fingers ±y, fingertips `depth` ahead of the translation."""
    approach, closing = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    R = np.stack([approach, closing, np.cross(approach, closing)], axis=1)
    t, depth = np.array([0.01, 0.02, 0.05]), 0.02
    row = np.concatenate([[0.7, 0.06, 0.02, depth], R.reshape(-1), t, [5]])
    gs = read_grasp_set(_npy(row[None]), gripper=PANDA)
    assert gs.format == "graspnet" and gs.scores.tolist() == [0.7]
    T = gs.poses[0]
    np.testing.assert_allclose(T[:3, 2], approach, atol=1e-15)  # hand z = approach
    np.testing.assert_allclose(T[:3, 0], closing, atol=1e-15)  # hand x = the closing (width) axis
    np.testing.assert_allclose(T[:3, 3] + PANDA.fingertip_z * T[:3, 2], t + depth * approach, atol=1e-15)  # same fingertips


@pytest.mark.skipif(not ACRONYM_REF.is_file(), reason=f"missing {ACRONYM_REF}")
def test_real_acronym_file():
    from graspgrid.io.acronym import read_acronym

    ref = read_acronym(ACRONYM_REF).transforms
    gs = read_grasp_set(ACRONYM_REF.read_bytes(), gripper=PANDA)
    assert gs.format == "acronym_h5" and len(gs) == len(ref)
    np.testing.assert_allclose(gs.poses, ref, atol=1e-5)  # ACRONYM stores float64 rotations good to ~1e-7
    other = read_grasp_set(ACRONYM_REF.read_bytes(), gripper=ROBOTIQ)  # a Panda grasp for the Robotiq: same TCP
    tcp_panda = gs.poses[:, :3, 3] + PANDA.tcp_z * gs.poses[:, :3, 2]
    np.testing.assert_allclose(other.poses[:, :3, 3] + ROBOTIQ.tcp_z * other.poses[:, :3, 2], tcp_panda, atol=1e-12)


# ------------------------------------------------------------------ bad files


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a))
    return buf.getvalue()


def _parquet(T: np.ndarray, drop: str | None = None) -> bytes:
    p, q = matrices_to_poses(T) if np.isfinite(T).all() else (T[:, :3, 3], np.tile([1.0, 0, 0, 0], (len(T), 1)))
    cols = {
        "position_x": p[:, 0],
        "position_y": p[:, 1],
        "position_z": p[:, 2],
        "quat_w": q[:, 0],
        "quat_x": q[:, 1],
        "quat_y": q[:, 2],
        "quat_z": q[:, 3],
    }
    cols.pop(drop, None)
    buf = pa.BufferOutputStream()
    pq.write_table(pa.table(cols), buf)
    return buf.getvalue().to_pybytes()


def _bad(data: bytes, field: str, row: int | None, match: str, fmt: str | None = None, **kw) -> GraspSetError:
    with pytest.raises(GraspSetError, match=match) as e:
        read_grasp_set(data, fmt, gripper=PANDA, **kw)
    assert (e.value.field, e.value.row) == (field, row), str(e.value)
    assert isinstance(e.value, SpecError)
    if row is not None:
        assert f"{field}: row {row}: " in str(e.value)
    return e.value


@pytest.mark.parametrize("fmt", ["acronym_h5", "graspgen", "npz", "npy", "graspnet", "contact_graspnet"])
def test_nan_and_reflection_name_the_row(filtered, fmt):
    field = {"acronym_h5": "grasps/transforms", "graspgen": "grasps/transforms", "npz": "transforms", "npy": "poses"}
    field.update(graspnet="grasp_array", contact_graspnet="pred_grasps_cam")
    cam = np.eye(4) if fmt == "contact_graspnet" else None
    T = filtered[1][:30].copy()
    nan = T.copy()
    nan[17, 1, 3] = np.nan
    _bad(_raw(nan, fmt), field[fmt], 17, "NaN", camera_to_object=cam)
    flip = T.copy()
    flip[9, :3, 0] *= -1  # det -1: a mirror, not a rotation
    _bad(_raw(flip, fmt), field[fmt], 9, r"rotation matrix is not orthonormal \(det -1", camera_to_object=cam)
    skew = T.copy()
    skew[4, :3, :3] *= 1.001
    _bad(_raw(skew, fmt), field[fmt], 4, "not orthonormal", camera_to_object=cam)


def _raw(T: np.ndarray, fmt: str) -> bytes:
    """``T`` in ``fmt`` without the writer's checks (the writers take only valid sets)."""
    if fmt == "graspnet":
        a = np.zeros((len(T), 17))
        a[:, 4:13] = T[:, :3, :3].reshape(-1, 9)
        a[:, 13:16] = T[:, :3, 3]
        return _npy(a)
    if fmt == "npy":
        return _npy(T)
    if fmt in ("npz", "contact_graspnet"):
        buf = io.BytesIO()
        np.savez(buf, **{"transforms" if fmt == "npz" else "pred_grasps_cam": T})
        return buf.getvalue()
    if fmt == "graspgen":
        return json.dumps({"grasps": {"transforms": np.where(np.isnan(T), None, T).tolist()}}).encode()
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f["grasps/transforms"] = T
    return buf.getvalue()


def test_wrong_shapes(filtered):
    T = filtered[1][:10]
    _bad(_npy(T[:, :3]), "poses", None, r"\(N,4,4\)", "npy")
    assert detect_format(_npy(np.zeros((5, 16))), None) == "npy"
    _bad(_npy(np.zeros((5, 16))), "poses", None, r"\(N,4,4\)")
    _bad(_npy(np.zeros((5, 16))), "grasp_array", None, r"\(N,17\)", "graspnet")
    _bad(_raw(T[:, :3], "acronym_h5"), "grasps/transforms", None, r"\(N,4,4\)")
    _bad(json.dumps({"grasps": {"transforms": [[1, 2, 3]]}}).encode(), "grasps/transforms", None, r"\(N,4,4\)")
    _bad(_npy(np.array(["a", "b"])), "poses", None, "numeric", "npy")
    last = T.copy()
    last[2, 3, 0] = 0.5
    _bad(_npy(last), "poses", 2, r"\[0, 0, 0, 1\]")


def test_missing_fields(filtered):
    T = filtered[1][:10]
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f["grasps/other"] = T
    _bad(buf.getvalue(), "grasps/transforms", None, "missing")
    _bad(_parquet(T, drop="quat_w"), "quat_w", None, "missing column")
    buf = io.BytesIO()
    np.savez(buf, transforms=T, scores=np.ones(4))
    _bad(buf.getvalue(), "scores", None, "4 scores for 10 grasps")
    buf = io.BytesIO()
    np.savez(buf, poses=T)
    _bad(buf.getvalue(), "format", None, "without transforms.npy")
    _bad(json.dumps({"grasps": {"poses": []}}).encode(), "grasps/transforms", None, "missing")
    y = yaml.dump(
        {
            "format": "isaac_grasp",
            "grasps": {"g0": {"position": [0, 0, 0], "orientation": {"w": 1, "xyz": [0, 0, 0]}}, "g1": {"position": [0, 0, 0]}},
        }
    )
    _bad(y.encode(), "grasps", 1, "missing 'orientation'")
    with pytest.raises(GraspSetError) as e:
        read_grasp_set(b"hello", gripper=PANDA)
    assert e.value.field == "format"


def test_scores_and_quaternions_checked_per_row(filtered):
    T = filtered[1][:10]
    s = np.ones(10)
    s[6] = np.inf
    _bad(write_grasp_set(GraspSet(T, s, "", ""), "npz", gripper=PANDA), "scores", 6, "NaN or infinite score")
    q = _parquet(T)
    t = pq.read_table(pa.BufferReader(q))
    w = t.column("quat_w").to_numpy().copy()
    w[3] += 0.1
    t = t.set_column(t.column_names.index("quat_w"), "quat_w", pa.array(w))
    buf = pa.BufferOutputStream()
    pq.write_table(t, buf)
    _bad(buf.getvalue().to_pybytes(), "poses", 3, "not a unit quaternion")


def test_truncated_files(filtered):
    T = filtered[1]
    h5 = write_grasp_set(GraspSet(T, None, "", ""), "acronym_h5", gripper=PANDA)
    e = _bad(h5[: len(h5) // 2], "file", None, "not a readable HDF5 file", "acronym_h5")
    assert "truncat" in str(e).lower() or "unable" in str(e).lower()
    npy = _npy(T)
    _bad(npy[:-100], "poses", None, "truncated")
    npz = write_grasp_set(GraspSet(T, None, "", ""), "npz", gripper=PANDA)
    with pytest.raises(GraspSetError):
        read_grasp_set(npz[: len(npz) // 2], "npz", gripper=PANDA)
    pq_bytes = write_grasp_set(GraspSet(T, None, "", ""), "parquet", gripper=PANDA)
    _bad(pq_bytes[:-30], "file", None, "not a readable Parquet")


@pytest.mark.parametrize("fmt", FORMATS)
def test_too_many_grasps(filtered, fmt):
    T = filtered[1][:12]
    cam = np.eye(4) if fmt == "contact_graspnet" else None
    data = write_grasp_set(GraspSet(T, np.ones(12), "", ""), fmt, gripper=PANDA, camera_to_object=cam)
    with pytest.raises(GraspSetError, match="12 grasps is over the limit of 10"):
        read_grasp_set(data, gripper=PANDA, camera_to_object=cam, max_grasps=10)
    assert len(read_grasp_set(data, gripper=PANDA, camera_to_object=cam, max_grasps=12)) == 12


def test_empty_set_and_foreign_hand():
    _bad(_npy(np.zeros((0, 4, 4))), "poses", None, "no grasps")
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f["grasps/transforms"] = np.eye(4)[None]
        f["gripper/type"] = "robotiq_2f85"
    _bad(buf.getvalue(), "gripper/type", None, "'robotiq_2f85' hand")
    assert len(read_grasp_set(buf.getvalue(), gripper=ROBOTIQ)) == 1


# ------------------------------------------------------------------ one known grasp in the viewer


def _known_grasp_files() -> dict[str, tuple[bytes, dict]]:
    """One grasp written by hand in every format's own convention: approach straight down (-z), fingers along the
    object's y, the TCP at (0.01, -0.02, 0.03); each with the read arguments it needs."""
    approach, closing = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    tcp = np.array([0.01, -0.02, 0.03])
    R = np.stack([closing, np.cross(approach, closing), approach], axis=1)  # hand x, y, z
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, tcp - PANDA.tcp_z * approach
    q = matrices_to_poses(T[None])[1][0]
    out: dict[str, tuple[bytes, dict]] = {}
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f["grasps/transforms"] = T[None]
        f["gripper/type"] = "panda"
    out["acronym_h5"] = (buf.getvalue(), {})
    out["graspgen"] = (_isaac_yaml(T[None], np.ones(1)), {})
    buf = io.BytesIO()
    np.savez(buf, transforms=T[None])
    out["npz"] = (buf.getvalue(), {})
    p = T[:3, 3]
    cols = dict(position_x=[p[0]], position_y=[p[1]], position_z=[p[2]], quat_w=[q[0]], quat_x=[q[1]], quat_y=[q[2]], quat_z=[q[3]])
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(cols), sink)
    out["parquet"] = (sink.getvalue().to_pybytes(), {})
    out["npy"] = (_npy(T[None]), {})
    # graspnet: rotation columns (approach, closing, height), translation 0.01 m short of the fingertips
    Rg = np.stack([approach, closing, np.cross(approach, closing)], axis=1)
    tips = T[:3, 3] + PANDA.fingertip_z * approach
    out["graspnet"] = (_npy(np.concatenate([[0.9, 0.05, 0.02, 0.01], Rg.reshape(-1), tips - 0.01 * approach, [0]])[None]), {})
    # contact_graspnet (build_6d_grasp): R = (base dir, approach x base dir, approach), t = contact + w/2 base dir -
    # 0.1034 approach, all in the camera frame: a contact on the -x pad of the grasp above
    Cinv = np.linalg.inv(CAMERA)
    w = 0.04
    contact = T[:3, 3] + 0.1034 * approach - w / 2 * closing
    a_c, b_c, c_c = Cinv[:3, :3] @ approach, Cinv[:3, :3] @ closing, Cinv[:3, :3] @ contact + Cinv[:3, 3]
    cgn = np.eye(4)
    cgn[:3, :3] = np.stack([b_c, np.cross(a_c, b_c), a_c], axis=1)
    cgn[:3, 3] = c_c + w / 2 * b_c - 0.1034 * a_c
    buf = io.BytesIO()
    np.savez(buf, pred_grasps_cam={-1: cgn[None]}, scores={-1: np.ones(1)})
    out["contact_graspnet"] = (buf.getvalue(), {"camera_to_object": CAMERA})
    assert set(out) == set(FORMATS)
    return out


def _marker_vertices(poses: np.ndarray) -> np.ndarray:
    """The viewer's marker vertices [m] for ``poses``, through the payload the dashboard and GLB use."""
    p, q = matrices_to_poses(poses)
    payload = grasp_payload(p, q, np.zeros(len(p), np.uint8))
    T = poses_to_matrices(np.reshape(payload["positions"], (-1, 3)), np.reshape(payload["quaternions"], (-1, 4)))
    return np.concatenate([np.asarray(_marker_mesh(t, "#000000", 0.002).vertices) for t in T])


@pytest.mark.parametrize("fmt", FORMATS)
def test_known_grasp_lands_where_the_viewer_draws_ours(fmt):
    approach, closing = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    ours = np.eye(4)
    ours[:3, :3] = np.stack([closing, np.cross(approach, closing), approach], axis=1)
    ours[:3, 3] = np.array([0.01, -0.02, 0.03]) - PANDA.tcp_z * approach
    data, kw = _known_grasp_files()[fmt]
    gs = read_grasp_set(data, gripper=PANDA, **kw)
    assert gs.format == fmt
    got, want = _marker_vertices(gs.poses), _marker_vertices(ours[None])
    np.testing.assert_allclose(got, want, atol=2e-6)  # the payload rounds to 1 µm
    # and where it should be: the finger tips fingertip_z down the approach from the base, ±max_opening/2 about the TCP in y
    tips = got[np.isclose(got[:, 2], got[:, 2].min())]
    assert got[:, 2].min() == pytest.approx(0.03 + PANDA.tcp_z - PANDA.fingertip_z - 0.001, abs=2e-6)
    assert sorted({round(float(y), 4) for y in tips[:, 1]}) == pytest.approx(
        [
            -0.02 - PANDA.max_opening / 2 - 0.001,
            -0.02 - PANDA.max_opening / 2 + 0.001,
            -0.02 + PANDA.max_opening / 2 - 0.001,
            -0.02 + PANDA.max_opening / 2 + 0.001,
        ],
        abs=1e-4,
    )


@pytest.mark.parametrize("fmt", FORMATS)
def test_corrupt_bytes_raise_only_grasp_set_errors(filtered, fmt):
    """Truncated, overwritten and spliced files: every parser's failure is a GraspSetError, never another exception."""
    T = filtered[1][:30]
    cam = np.eye(4) if fmt == "contact_graspnet" else None
    good = write_grasp_set(GraspSet(T, _scores(30), "", ""), fmt, gripper=PANDA, camera_to_object=cam)
    rng = np.random.default_rng(11)
    refused = 0
    for trial in range(90):
        d = bytearray(good)
        if trial % 3 == 0:
            d = d[: int(rng.integers(0, len(d)))]
        elif trial % 3 == 1:
            for i in rng.integers(0, len(d), 5):
                d[int(i)] = int(rng.integers(0, 256))
        else:
            i = int(rng.integers(0, len(d)))
            d = d[:i] + bytes(rng.integers(0, 256, 20, dtype=np.uint8)) + d[i:]
        for f in (fmt, None):
            try:
                gs = read_grasp_set(bytes(d), f, gripper=PANDA, camera_to_object=cam)
            except GraspSetError:
                refused += 1
            else:  # a change the format cannot see (a score's bits, padding): still a whole, valid set
                assert len(gs) == 30 and np.isfinite(gs.poses).all()
    assert refused > 60
