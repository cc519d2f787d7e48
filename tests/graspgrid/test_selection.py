"""Real-robot grasp selection: farthest-point spread under ρ, the support plane, the outputs, bad input.

The job is a real one: the built-in box on a 2 cm / L = 0 grid, filtered and simulated in MuJoCo in this process
(~180 successful grasps).
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.io.chunkio import read_chunk
from graspgrid.scoring.metrics import OMEGA_GRASPGRID_V1, rho_matrix
from graspgrid.scoring.robustness import robust_reference
from graspgrid.scoring.selection import (
    JobGrasps,
    SelectionSpec,
    farthest_point_sampling,
    job_grasps,
    min_pairwise_rho,
    part_vertices,
    plane_collisions,
    select_grasps,
    stable_pose,
    write_selection,
)

EPS, GAMMA = 0.3, 0.05  # rad of ρ (paper ω: ~34 mm-deg; a lattice step is 0.17, a rotation step 0.52), share


@pytest.fixture(scope="module")
def box_job(tmp_path_factory):
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.pipeline import ChunkProcessor
    from graspgrid.simulation.spec import SimulationSpec

    obj = resolve_object("builtin:box")
    out = tmp_path_factory.mktemp("job")
    proc = ChunkProcessor(obj, GridSpec(step=0.02, so3_level=0, chunk_size=4096), sim_spec=SimulationSpec())
    for k in range(proc.plan.num_chunks):
        proc.process(k, out)
    files = sorted(out.rglob("chunk-*.parquet"))
    grasps = job_grasps(((f, *read_chunk(f)) for f in files), str(out))
    return obj, grasps, files


def test_job_grasps_rows_line_up_with_the_reference(box_job):
    _, g, _ = box_job
    assert len(g.reference) == g.rows.num_rows > 20
    assert all(g.rows.column("object_in_gripper").to_pylist())
    np.testing.assert_array_equal(g.rows.column("position_x").to_numpy(), g.reference.positions[:, 0])


def test_farthest_point_sampling_against_brute_force():
    rng = np.random.default_rng(0)
    t, q = rng.uniform(-0.05, 0.05, (300, 3)), rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t[10], q[10] = t[11], -q[11]  # a tie (the same pose twice)
    picks, gaps = farthest_point_sampling(t, q, 40, 7)
    D = rho_matrix(t, q, t, q)
    want = [7]
    for _ in range(39):
        want.append(int(np.argmax(np.where(np.isin(np.arange(300), want), -1, D[:, want].min(axis=1)))))
    np.testing.assert_array_equal(picks, want)
    assert np.isinf(gaps[0]) and np.all(np.diff(gaps[1:]) <= 1e-12)  # each pick no farther than the one before
    assert len(farthest_point_sampling(t, q, 1000, 0)[0]) == 300  # n > N: every pose once
    assert len(set(farthest_point_sampling(t, q, 1000, 0)[0].tolist())) == 300


def test_plane_collisions_of_box_and_convex_parts():
    """A part collides iff one of its vertices lies below z = 0; box and convex-mesh grippers alike."""
    rest = np.eye(4)  # the plane is the object frame's z = 0
    ident, flip = np.array([1.0, 0, 0, 0]), np.array([0.0, 1.0, 0, 0])  # approach +z (up) / -z (down)
    tried = 0
    for name in ("franka_panda", "franka_panda_boxes"):
        try:
            gripper = builtin_gripper(name)
        except SpecError:
            continue
        tried += 1
        low = min(float(part_vertices(p)[:, 2].min()) for p in gripper.collision_parts)
        high = max(float(part_vertices(p)[:, 2].max()) for p in gripper.collision_parts)
        T = poses_to_matrices(
            np.array([[0, 0, -low + 1e-4], [0, 0, -low - 1e-3], [0.2, 0, high + 1e-4], [0, 0, high - 1e-3]]),
            np.stack([ident, ident, flip, flip]),
        )
        np.testing.assert_array_equal(plane_collisions(T, rest, gripper), [False, True, False, True], err_msg=name)
        # the resting transform applies: lifting the plane by 1 cm makes the clear pose collide
        lifted = np.eye(4)
        lifted[2, 3] = -0.01
        assert plane_collisions(T[:1], lifted, gripper).all()
    assert tried >= 1


def _random_min_rho(t, q, k, seeds=range(20)) -> list[float]:
    """Min pairwise ρ of k poses drawn at random from (t, q), one value per seed."""
    out = []
    for seed in seeds:
        pick = np.random.default_rng(seed).choice(len(t), size=k, replace=False)
        out.append(float(min_pairwise_rho(t[pick], q[pick]).min()))
    return out


def test_selection_is_diverse_robust_and_clear_of_the_plane(box_job, tmp_path):
    obj, g, _ = box_job
    gripper = builtin_gripper(g.reference.spec.gripper)
    spec = SelectionSpec(robust_eps=EPS, gamma=GAMMA, n=100, k=5, support="stable-pose")
    sel = select_grasps(g, obj.mesh, gripper, spec)
    rp, rq, members, _ = robust_reference(
        g.reference.spec.step, g.reference.spec.orientations(), g.reference.orientation, g.reference.ijk, EPS, GAMMA
    )
    assert len(sel.chosen) == 5 and set(sel.chosen.tolist()) <= set(members.tolist())
    assert np.all(sel.robustness >= GAMMA)
    # none of the chosen grasps reaches below the plane in the most probable resting pose
    rest, prob = stable_pose(obj.mesh)
    np.testing.assert_array_equal(sel.rest, rest)
    chosen_T = poses_to_matrices(g.reference.positions[sel.chosen], g.reference.quats[sel.chosen])
    assert not plane_collisions(chosen_T, rest, gripper).any()
    assert sel.spread_collides.any()  # the plane did remove some (the box lies on a face, grasps come from below)
    # farther apart than k random robust grasps that clear the plane too, over 20 seeds
    clear = ~plane_collisions(poses_to_matrices(rp, rq), rest, gripper)
    chosen_min = float(sel.nearest_chosen.min())
    randoms = _random_min_rho(rp[clear], rq[clear], 5)
    # support none: the whole robust set is the pool
    free = select_grasps(g, obj.mesh, gripper, SelectionSpec(robust_eps=EPS, gamma=GAMMA, n=100, k=5, support="none"))
    free_min, free_randoms = float(free.nearest_chosen.min()), _random_min_rho(rp, rq, 5)
    print(
        json.dumps(
            {
                "references": len(g.reference),
                "robust_set": len(members),
                "robust_clear": int(clear.sum()),
                "spread": len(sel.spread),
                "spread_colliding": int(sel.spread_collides.sum()),
                "stable_pose": {"chosen_min_rho": chosen_min, "random_median": float(np.median(randoms)), "random_max": max(randoms)},
                "none": {"chosen_min_rho": free_min, "random_median": float(np.median(free_randoms)), "random_max": max(free_randoms)},
                "rest_probability": prob,
            }
        )
    )
    assert chosen_min > max(randoms) and free_min > max(free_randoms)
    assert not free.spread_collides.any() and free.rest is None and free_min >= chosen_min - 1e-12
    # deterministic
    again = select_grasps(g, obj.mesh, gripper, spec)
    np.testing.assert_array_equal(again.chosen, sel.chosen)
    # omega is the selection's: another reading gives distances twice as large
    v1 = select_grasps(
        g, obj.mesh, gripper, SelectionSpec(robust_eps=2 * EPS, gamma=GAMMA, n=100, k=5, support="none", omega=OMEGA_GRASPGRID_V1)
    )
    assert v1.robust_set_size == free.robust_set_size  # the same balls: ε and ω both doubled

    # outputs: Parquet rows with robustness and ρ to the nearest chosen, the ACRONYM h5, a PNG
    paths = write_selection(
        tmp_path / "sel", sel, g, obj, gripper, simulation_spec=_sim_spec(box_job), grid_spec=g.reference.spec.to_dict(), job_id="ab" * 16
    )
    t = pq.read_table(paths["poses"])
    assert t.num_rows == 5 and t.column("rank").to_pylist() == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(t.column("rho_to_nearest_chosen").to_numpy(), sel.nearest_chosen)
    np.testing.assert_allclose(t.column("robustness").to_numpy(), sel.robustness)
    assert json.loads(t.schema.metadata[b"graspgrid.scoring.selection"])["chosen"] == 5
    with h5py.File(paths["acronym"]) as f:
        T = f["grasps/transforms"][()]
        assert T.shape == (5, 4, 4) and np.all(f["grasps/qualities/flex/object_in_gripper"][()] == 1)
    np.testing.assert_allclose(T, chosen_T, atol=1e-12)
    assert open(paths["plot"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def _sim_spec(box_job) -> dict:
    _, _, files = box_job
    return read_chunk(files[0])[1].simulation_spec


def test_bad_input(box_job, tmp_path):
    obj, g, _ = box_job
    gripper = builtin_gripper(g.reference.spec.gripper)
    with pytest.raises(SpecError, match="k = 6 chosen grasps is more than the n = 5"):
        SelectionSpec(robust_eps=EPS, n=5, k=6)
    with pytest.raises(SpecError, match="unknown support mode 'table'"):
        SelectionSpec(robust_eps=EPS, support="table")
    for kw, match in (
        (dict(robust_eps=-1), "robust_eps"),
        (dict(robust_eps=EPS, gamma=2), "gamma"),
        (dict(robust_eps=EPS, n=0), "n must be"),
        (dict(robust_eps=EPS, omega=0), "omega"),
    ):
        with pytest.raises(SpecError, match=match):
            SelectionSpec(**kw)
    with pytest.raises(SpecError, match=r"robust set .* is empty"):
        select_grasps(g, obj.mesh, gripper, SelectionSpec(robust_eps=EPS, gamma=1.0))
    with pytest.raises(SpecError, match="fewer than k = 5"):
        select_grasps(g, obj.mesh, gripper, SelectionSpec(robust_eps=EPS, gamma=GAMMA, n=5, k=5))
    # a job without simulation labels
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.pipeline import ChunkProcessor

    out = tmp_path / "filtered"
    proc = ChunkProcessor(resolve_object("builtin:box"), GridSpec(step=0.05, so3_level=0, chunk_size=1 << 16))
    proc.process(0, out)
    f = next(out.rglob("chunk-*.parquet"))
    with pytest.raises(SpecError, match="no simulation labels"):
        job_grasps([(f, *read_chunk(f))], "job X")
    assert isinstance(g, JobGrasps)
