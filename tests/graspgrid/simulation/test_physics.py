"""Physics acceptance tests: real MuJoCo, synthetic objects; each could fail."""

import numpy as np
import pytest

from graspgrid.filtering.exact import FeasibilityFilter, Outcome
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.simulation.rollout import GraspSimulator
from graspgrid.simulation.spec import SimulationSpec

from .conftest import BOX_ACROSS_5CM, FINGERTIP_Z, TCP_Z, hand_pose, rot_y

# The poses here are constructed from the box Panda's faces (pads on the 5 cm faces, fingertips on an
# edge), so the hand is the box Panda; the convex-part Panda is simulated in test_model / test_rollout.
GRIPPER = "franka_panda_boxes"
BOXES = builtin_gripper(GRIPPER)


@pytest.fixture(scope="module")
def box_sim(box, sim_cache):
    with GraspSimulator(box, SimulationSpec(gripper=GRIPPER), cache_dir=sim_cache) as sim:
        yield sim


def test_box_centre_grasp_across_5cm_is_held_firmly(box, box_sim):
    T = np.stack([hand_pose(BOX_ACROSS_5CM, [0, dy, TCP_Z + dz]) for dy, dz in [(0, 0), (0.01, 0), (0, 0.005)]])
    assert np.all(FeasibilityFilter(box, BOXES).classify_matrices(T) == Outcome.FEASIBLE)
    r = box_sim.simulate(T)
    assert list(r.status) == ["ok"] * 3
    assert r.object_in_gripper.all()
    # the pads end on the 5 cm faces (less than 0.5 mm of penetration in all)
    assert np.allclose(r.final_opening, 0.05, atol=5e-4)
    # a firm grasp: the object hardly moves relative to the hand
    assert np.all(r.closing_linear < 1e-3) and np.all(r.closing_angular < 0.01)
    assert np.all(r.shaking_linear < 0.01) and np.all(r.shaking_angular < 0.15)


def test_box_approached_across_its_10cm_side_is_not_feasible(box):
    """Closing across the 10 cm side: wider than the 8 cm opening, so the open fingers collide."""
    R = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # the box's 10 cm z axis along the closing axis x
    T = np.stack([hand_pose(R, [0, 0, TCP_Z + dz]) for dz in (0.0, 0.01, 0.02, 0.03)])
    assert np.all(FeasibilityFilter(box, BOXES).classify_matrices(T) == Outcome.COLLISION)


def test_fingertips_catching_only_an_edge_mostly_lose_the_box_while_shaking(box, box_sim):
    """The box turned 45° about the hand's y: only its edge (a 90° wedge) reaches between the fingertips.

    The pads meet the wedge's faces at 45° (= atan of friction 1.0): the squeeze wedges the
    box at the fingertips (still touching both fingers after closing), and the shakes drive it out.
    """
    R = rot_y(45.0) @ BOX_ACROSS_5CM
    half_diag = 0.025 * np.sqrt(2)
    # wedge apex 2..10 mm short of the fingertips; the box's widest section lies beyond them
    zs = [FINGERTIP_Z + half_diag - depth for depth in (0.026, 0.022, 0.018, 0.014, 0.010, 0.006)]
    T = np.stack([hand_pose(R, [0, 0, z]) for z in zs])
    assert np.all(FeasibilityFilter(box, BOXES).classify_matrices(T) == Outcome.FEASIBLE)
    r = box_sim.simulate(T)
    assert np.all(r.status == "ok")
    lost = ~r.object_in_gripper
    assert lost.mean() >= 0.75
    # held through the closing, lost while shaking
    assert np.mean(r.in_gripper_after_closing & lost) >= 0.75
    assert np.all(r.in_gripper_after_closing[r.object_in_gripper])
    assert np.all(r.shaking_linear[lost] + r.closing_linear[lost] > 0.05)


def test_fingers_on_a_thin_cup_rim_do_not_pass_through_the_wall(cup, sim_cache):
    """Pads straddling the 5 mm wall of the cup at its rim, from above, at several depths and azimuths."""
    R = np.diag([-1.0, 1, -1])  # the cup's axis against the approach axis
    Ts = []
    for depth in (0.005, 0.01, 0.015):
        for az in (0.0, 10.0, 30.0, 45.0):
            a = np.radians(az)
            Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
            Rh = R @ Rz.T
            c = np.array([0, 0, FINGERTIP_Z - depth]) - Rh @ (Rz @ np.array([0.0375, 0, 0.04]))
            Ts.append(hand_pose(Rh, c))
    Ts = np.stack(Ts)
    assert np.all(FeasibilityFilter(cup, BOXES).classify_matrices(Ts) == Outcome.FEASIBLE)
    with GraspSimulator(cup, SimulationSpec(gripper=GRIPPER), cache_dir=sim_cache) as sim:
        assert len(sim.gm.decomposition) > 4
        r = sim.simulate(Ts)
    assert np.all(r.status == "ok")
    # the pads stop on the wall: 5 mm plus what the convex pieces add, never (nearly) closed
    assert np.all(r.final_opening > 0.004), r.final_opening
    assert np.all(r.final_opening < 0.012), r.final_opening
    assert r.object_in_gripper.mean() >= 0.9


def test_mujoco_default_softness_would_pass_through_the_wall(cup, sim_cache):
    """The counter-check: with MuJoCo's default solref/solimp and no finger inertia, the fingers sink through."""
    soft = SimulationSpec(solref_timeconst=0.02, solimp_dmin=0.9, solimp_dmax=0.95, finger_armature=0.0, gripper=GRIPPER)
    R = np.diag([-1.0, 1, -1])
    T = hand_pose(R, np.array([0, 0, FINGERTIP_Z - 0.01]) - R @ np.array([0.0375, 0, 0.04]))
    with GraspSimulator(cup, soft, cache_dir=sim_cache) as sim:
        r = sim.simulate(T[None])
    assert r.final_opening[0] < 0.002


def test_motion_integrals_separate_firm_from_slipping(box, box_sim, sim_cache):
    T = hand_pose(BOX_ACROSS_5CM, [0, 0, TCP_Z])[None]
    firm = box_sim.simulate(T)
    # the same grasp with slippery pads and a feeble squeeze: the shakes drag the box out
    slippery = SimulationSpec(friction=0.05, grasp_force=0.5, gripper=GRIPPER)
    with GraspSimulator(box, slippery, cache_dir=sim_cache) as sim:
        slip = sim.simulate(T)
    assert firm.object_in_gripper[0]
    assert firm.shaking_linear[0] < 0.01 and firm.shaking_angular[0] < 0.15
    assert slip.shaking_linear[0] > 10 * firm.shaking_linear[0]
    assert slip.shaking_linear[0] > 0.05
