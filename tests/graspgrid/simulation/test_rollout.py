"""Batching, determinism and the divergence choke point."""

import numpy as np
import pytest

from graspgrid.errors import DeterministicError, SimulationDivergedError
from graspgrid.simulation.model import NSENSOR, SENSOR_LAYOUT
from graspgrid.simulation.rollout import GraspSimulator, check_trajectory
from graspgrid.simulation.spec import SimulationSpec

from .conftest import BOX_ACROSS_5CM, TCP_Z, hand_pose, rot_y


def _mixed_poses(n=24, seed=0):
    """Held, lost and squeezed-out grasps of the box, in random order."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        R = rot_y(rng.uniform(-60, 60)) @ BOX_ACROSS_5CM
        out.append(hand_pose(R, [rng.uniform(-0.01, 0.01), rng.uniform(-0.03, 0.03), TCP_Z + rng.uniform(-0.005, 0.04)]))
    return np.stack(out)


def _arrays(r):
    return [r.status, r.object_in_gripper, r.closing_linear, r.closing_angular, r.shaking_linear, r.shaking_angular, r.final_opening]


def _bit_identical(a, b):
    for x, y in zip(_arrays(a), _arrays(b)):
        if x.dtype == object or x.dtype == bool:
            assert np.array_equal(x, y)
        else:
            assert np.array_equal(x.view(np.uint64), y.view(np.uint64))


def test_results_bit_identical_for_threads_and_batches(box, sim_cache):
    T = _mixed_poses()
    spec = SimulationSpec()
    with GraspSimulator(box, spec, nthread=1, batch_size=24, cache_dir=sim_cache) as s1:
        ref = s1.simulate(T)
        # same simulator again: no state leaks from one call to the next
        _bit_identical(ref, s1.simulate(T))
    with GraspSimulator(box, spec, nthread=2, batch_size=7, cache_dir=sim_cache) as s2:
        _bit_identical(ref, s2.simulate(T))
        # another grouping: reversed order, then compare per grasp
        rev = s2.simulate(T[::-1])
    with GraspSimulator(box, spec, nthread=2, batch_size=5, cache_dir=sim_cache) as s3:
        alone = s3.simulate(T[3:4])
    for x, y in zip(_arrays(ref), _arrays(rev)):
        assert np.array_equal(x, y[::-1], equal_nan=x.dtype.kind == "f")
    for x, y in zip(_arrays(ref), _arrays(alone)):
        assert np.array_equal(x[3:4], y, equal_nan=x.dtype.kind == "f")
    # the mixture really mixes outcomes
    assert 0 < ref.object_in_gripper.sum() < len(T)


def _record(T=200, dt=0.002):
    s = np.zeros((T, NSENSOR))
    s[:, SENSOR_LAYOUT["clock"][0]] = np.arange(T) * dt
    s[:, SENSOR_LAYOUT["quat"][0]] = 1.0
    s[:, SENSOR_LAYOUT["pos"][0] + 2] = 0.1
    return s


def test_choke_point_accepts_a_calm_record():
    check_trajectory(_record(), SimulationSpec())


@pytest.mark.parametrize(
    "damage, words",
    [
        (lambda s: s.__setitem__((50, 1), np.nan), "non-finite"),
        (lambda s: s.__setitem__((60, 2), np.inf), "non-finite"),
        (lambda s: s.__setitem__((slice(100, None), 0), 0.0), "clock"),
        (lambda s: s.__setitem__((slice(120, None), 1), 1.0), "runaway object speed"),  # 1 m in one 2 ms step
        (lambda s: s.__setitem__((slice(120, None), slice(4, 8)), [0.0, 1.0, 0.0, 0.0]), "runaway object spin"),
    ],
)
def test_choke_point_raises_typed_errors(damage, words):
    s = _record()
    damage(s)
    with pytest.raises(SimulationDivergedError, match=words) as e:
        check_trajectory(s, SimulationSpec())
    assert isinstance(e.value, DeterministicError)


def test_choke_point_raises_on_mujoco_warnings():
    with pytest.raises(SimulationDivergedError, match="mjWARN_BADQACC"):
        check_trajectory(_record(), SimulationSpec(), "mjWARN_BADQACC")


def test_diverging_grasps_are_recorded_unstable_not_raised(box, sim_cache):
    """A real simulation that breaks the spec's speed limit becomes 'unstable' rows; the batch goes on."""
    strict = SimulationSpec(max_linear_speed=0.1)  # the squeezed-out edge grasp moves faster than 0.1 m/s
    wedge = hand_pose(rot_y(45.0) @ BOX_ACROSS_5CM, [0, 0, 0.1122 + 0.0354 - 0.01])
    firm = hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z])
    with GraspSimulator(box, strict, cache_dir=sim_cache) as sim:
        r = sim.simulate(np.stack([firm, wedge, firm]))
    assert list(r.status) == ["ok", "unstable", "ok"]
    assert r.object_in_gripper.tolist() == [True, False, True]
    assert "runaway" in r.reasons[1]
    cols = r.columns()
    assert cols["sim_status"] == ["ok", "unstable", "ok"]
    assert cols["object_motion_during_shaking_linear"][1] is None and cols["final_opening"][1] is None
    assert cols["final_opening"][0] is not None


def test_empty_batch(box, sim_cache):
    with GraspSimulator(box, cache_dir=sim_cache) as sim:
        r = sim.simulate(np.zeros((0, 4, 4)))
    assert len(r) == 0 and r.columns()["sim_status"] == []


def test_mujoco_warning_is_attributed_to_its_grasp(box, sim_cache, tmp_path, monkeypatch):
    """A pose 1e12 m away makes MuJoCo warn (huge qpos); only that grasp becomes unstable, the others are unchanged."""
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    firm = hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z])
    far = firm.copy()
    far[0, 3] = 1e12
    with GraspSimulator(box, SimulationSpec(), nthread=2, batch_size=3, cache_dir=sim_cache) as sim:
        r = sim.simulate(np.stack([firm, far, firm]))
        ref = sim.simulate(firm[None])
    assert list(r.status) == ["ok", "unstable", "ok"]
    assert "MuJoCo warning" in r.reasons[1] and "huge value in QPOS" in r.reasons[1]
    assert 0 not in r.reasons and 2 not in r.reasons
    assert r.shaking_linear[0] == ref.shaking_linear[0] == r.shaking_linear[2]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # the handler keeps MuJoCo from logging to cwd


def test_non_finite_poses_are_rejected(box, sim_cache):
    from graspgrid.errors import SpecError

    bad = np.eye(4)[None].copy()
    bad[0, 0, 3] = np.nan
    with GraspSimulator(box, SimulationSpec(), cache_dir=sim_cache) as sim, pytest.raises(SpecError):
        sim.simulate(bad)


def test_choke_point_raises_on_huge_values():
    s = _record()
    s[10:, 1] = 1e12
    with pytest.raises(SimulationDivergedError):
        check_trajectory(s, SimulationSpec())
