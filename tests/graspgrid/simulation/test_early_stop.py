"""Phase-by-phase episodes: exact continuation across phases, and early stopping that changes no result."""

from __future__ import annotations

from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np
import pytest

from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.simulation import GraspSimulator, SimulationSpec, build_model
from graspgrid.simulation.episode import EpisodeRunner
from graspgrid.simulation.rollout import trajectory_labels

from .conftest import BOX_ACROSS_5CM, TCP_Z, hand_pose

SHARED_YCB = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "ycb"


def _feasible_grid_grasps(obj, n: int, grid: GridSpec, seed: int = 0) -> np.ndarray:
    """(n,4,4) feasible grasps drawn at random from ``obj``'s grid (ids are orientation-major: shuffle)."""
    plan = GridPlan.build(obj.bounds, grid)
    filt = FeasibilityFilter(obj, grid.gripper_description())
    rng = np.random.default_rng(seed)
    ids = rng.permutation(np.unique(rng.integers(0, plan.total, size=40 * n)))
    _, pos, quat = plan.poses(ids)
    keep = filt.classify(pos, quat) == Outcome.FEASIBLE
    T = poses_to_matrices(pos[keep], quat[keep])[:n]
    assert len(T) == n
    return T


def _fields(r):
    return {
        "status": r.status,
        "object_in_gripper": r.object_in_gripper,
        "closing_linear": r.closing_linear,
        "closing_angular": r.closing_angular,
        "shaking_linear": r.shaking_linear,
        "shaking_angular": r.shaking_angular,
        "final_opening": r.final_opening,
        "in_gripper_after_closing": r.in_gripper_after_closing,
        "episode_steps": r.episode_steps,
    }


def _assert_identical(a, b):
    for name, x in _fields(a).items():
        y = _fields(b)[name]
        if x.dtype.kind == "f":  # bitwise, NaN positions included
            assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), name
        else:
            assert np.array_equal(x, y), name
    assert a.reasons == b.reasons


@pytest.fixture(scope="module")
def box_grasps(box):
    return _feasible_grid_grasps(box, 300, GridSpec(step=0.005, so3_level=2))


def test_phase_segments_continue_bitwise_like_one_rollout(box, sim_cache, box_grasps):
    """Records rolled out phase by phase (state + warm start carried) equal one rollout of the whole episode."""
    T = box_grasps[:40]
    spec = SimulationSpec()
    gm = build_model(box, spec, cache_dir=sim_cache)
    m = gm.model
    states = gm.initial_states(T)
    _, whole = mujoco.rollout.rollout(m, mujoco.MjData(m), states, gm.controls[None], initial_warmstart=np.zeros((len(T), m.nv)))
    for nthread in (1, 2):
        runner = EpisodeRunner(m, gm.controls, spec.phase_steps, nthread)
        try:
            episodes = runner.run(states, lambda rec, w: False)
        finally:
            runner.close()
        seg = np.stack([e.record for e in episodes])
        assert seg.shape == whole.shape
        assert np.array_equal(seg.view(np.uint64), whole.view(np.uint64))
        assert all(e.warning is None and e.steps == spec.total_steps for e in episodes)
    # episodes that end after a phase keep the row the next phase begins with (computed, not simulated)
    for k, (_, b) in enumerate(runner.segments[:-1]):
        runner = EpisodeRunner(m, gm.controls, spec.phase_steps, 2)
        try:
            episodes = runner.run(states, lambda rec, w, b=b: len(rec) == b + 1)
        finally:
            runner.close()
        for i, e in enumerate(episodes):
            assert e.steps == b and e.record.shape == (b + 1, m.nsensordata)
            assert np.array_equal(e.record.view(np.uint64), whole[i, : b + 1].view(np.uint64)), (k, i)
    # the warm start matters: restarting each phase from a zero warm start changes some trajectories
    runner = EpisodeRunner(m, gm.controls, spec.phase_steps, 1)
    try:
        cold = []
        for i in range(len(T)):
            s, parts = states[i : i + 1], []
            for a, b in runner.segments:
                st, se = mujoco.rollout.rollout(m, mujoco.MjData(m), s, gm.controls[None, a:b], initial_warmstart=np.zeros((1, m.nv)))
                parts.append(se[0])
                s = st[:, -1]
            cold.append(np.concatenate(parts))
    finally:
        runner.close()
    assert not np.array_equal(np.stack(cold), whole)


def _check_early_stop_equivalence(obj, T, sim_cache, model=None):
    spec = SimulationSpec()
    gm = model or build_model(obj, spec, cache_dir=sim_cache)
    with GraspSimulator(obj, spec, model=gm, early_stop=False, batch_size=64) as sim:
        full = sim.simulate(T)
    for nthread in (1, 2):
        for batch in (1, 7, 64):
            with GraspSimulator(obj, spec, model=gm, nthread=nthread, batch_size=batch) as sim:
                assert sim.early_stop  # the default
                _assert_identical(full, sim.simulate(T))
    with GraspSimulator(obj, spec, model=gm, nthread=2, batch_size=7, early_stop=False) as sim:
        _assert_identical(full, sim.simulate(T))
    return full, spec


def _check_episode_rule(r, spec):
    """The stopped grasps are exactly the lost-at-a-phase-end ones, with the documented records."""
    n_close, n_lin, _ = spec.phase_steps
    ok = r.status == "ok"
    stopped = r.episode_steps < spec.total_steps
    assert np.all(np.isin(r.episode_steps[ok], [n_close, n_close + n_lin, spec.total_steps]))
    assert not np.any(r.object_in_gripper[stopped])
    after_close = ok & (r.episode_steps == n_close)
    assert np.array_equal(after_close, ok & ~r.in_gripper_after_closing)
    # lost while closing: no shaking in the episode (null); every other ok grasp has its shaking motion
    assert np.all(np.isnan(r.shaking_linear[after_close])) and np.all(np.isnan(r.shaking_angular[after_close]))
    assert np.all(np.isfinite(r.shaking_linear[ok & ~after_close]))
    assert np.all(np.isfinite(r.closing_linear[ok])) and np.all(np.isfinite(r.final_opening[ok]))
    return stopped


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_early_stop_is_identical_to_full_length_on_the_box(box, sim_cache, box_grasps):
    full, spec = _check_early_stop_equivalence(box, box_grasps, sim_cache)
    stopped = _check_episode_rule(full, spec)
    # the comparison means something: most grasps stop early, some are held to the end
    assert stopped.mean() > 0.3 and full.object_in_gripper.sum() >= 10


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED_YCB / "025_mug").is_dir(), reason="needs ../shared/data/ycb (the YCB mug mesh)")
def test_early_stop_is_identical_to_full_length_on_the_ycb_mug(ycb_object):
    mug = ycb_object("025_mug")
    T = _feasible_grid_grasps(mug, 200, GridSpec(step=0.005, so3_level=3))
    full, spec = _check_early_stop_equivalence(mug, T, None)  # default decomposition cache: CoACD once per machine
    stopped = _check_episode_rule(full, spec)
    assert stopped.mean() > 0.3 and full.object_in_gripper.sum() >= 5


def test_labels_accept_a_record_ending_at_a_phase_end(box, sim_cache, box_grasps):
    """Early stopping labels records cut at phase ends: trajectory_labels must take them."""
    spec = SimulationSpec()
    gm = build_model(box, spec, cache_dir=sim_cache)
    m = gm.model
    _, sens = mujoco.rollout.rollout(
        m, mujoco.MjData(m), gm.initial_states(box_grasps[:1]), gm.controls[None], initial_warmstart=np.zeros((1, m.nv))
    )
    n_close = spec.phase_steps[0]
    lab = trajectory_labels(sens[0, : n_close + 1], spec, gm.gripper.max_opening)
    full = trajectory_labels(sens[0], spec, gm.gripper.max_opening)
    assert lab["closing_linear"] == full["closing_linear"] and lab["closing_angular"] == full["closing_angular"]
    assert lab["in_gripper_after_closing"] == full["in_gripper_after_closing"]
    assert lab["shaking_linear"] == 0.0


def test_every_unstable_grasp_carries_its_reason(box, sim_cache, box_grasps):
    """A tiny speed limit makes many grasps unstable: each has a non-empty reason, each ok grasp none."""
    strict = SimulationSpec(max_linear_speed=0.1)
    with GraspSimulator(box, strict, cache_dir=sim_cache, nthread=2, batch_size=16) as sim:
        r = sim.simulate(box_grasps[:60])
    cols = r.columns()
    unstable = r.status == "unstable"
    assert 0 < unstable.sum() < len(r)
    reasons = cols["sim_unstable_reason"]
    assert len(reasons) == len(r)
    for i, (status, reason) in enumerate(zip(cols["sim_status"], reasons)):
        if status == "unstable":
            assert isinstance(reason, str) and reason and reason == r.reasons[i]
        else:
            assert reason is None
    assert any("runaway object speed" in s for s in reasons if s)


def test_warnings_of_several_grasps_on_one_worker_each_land_on_their_grasp(box, sim_cache, tmp_path, monkeypatch):
    """Two grasps that make MuJoCo warn, run one after the other on the same data: both are flagged."""
    monkeypatch.chdir(tmp_path)
    firm = hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z])
    far = firm.copy()
    far[0, 3] = 1e12
    with GraspSimulator(box, SimulationSpec(), nthread=1, batch_size=8, cache_dir=sim_cache) as sim:
        r = sim.simulate(np.stack([far, firm, far, firm]))
    assert list(r.status) == ["unstable", "ok", "unstable", "ok"]
    assert "huge value in QPOS" in r.reasons[0] and "huge value in QPOS" in r.reasons[2]
    assert r.object_in_gripper[1] and r.object_in_gripper[3]
