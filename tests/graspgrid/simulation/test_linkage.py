"""The Robotiq 2F-85 simulated with its own linkage (built-in gripper file, no shared data), and pads as geoms."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.grippers import gripper_from_text
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.grippers.description import LinkageSimulationUnsupported
from graspgrid.simulation import GraspSimulator, SimulationSpec, build_model
from graspgrid.simulation.model import SENSOR_LAYOUT, STATE_SPEC

from .conftest import BOX_ACROSS_5CM, hand_pose, rot_y

SPEC = SimulationSpec(gripper="robotiq_2f85")
GRIPPERS_DIR = Path(__file__).resolve().parents[3] / "graspgrid" / "grippers"


@pytest.fixture(scope="module")
def g2f85():
    return builtin_gripper("robotiq_2f85")


@pytest.fixture(scope="module")
def model(box, sim_cache):
    return build_model(box, SPEC, cache_dir=sim_cache)


def _far_pose() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, -1.0]  # the object 1 m beyond the fingertips: nothing between the fingers
    return T


def test_model_has_the_linkage_joints_tendon_and_constraints(model):
    m = model.model
    names = {m.joint(j).name for j in range(m.njnt)}
    for side in ("left", "right"):
        for member in ("driver", "coupler", "spring_link", "follower"):
            assert f"{side}_{member}_joint" in names
    assert m.ntendon == 1 and m.neq == 3  # the drive tendon; two loop closures and the driver coupling
    # the two drive motors act on the tendon with the 2F-85's torque: 2 x 235 N x travel / range
    g = model.gripper
    assert np.allclose(m.actuator_gear[:2, 0].sum(), 2 * 235.0 * g.finger_travel / 0.8)
    assert list(m.actuator_trntype[:2]) == [mujoco.mjtTrn.mjTRN_TENDON] * 2


def test_collision_geoms_are_the_filter_parts(model, g2f85):
    """Every convex part of the gripper file is a mesh geom whose open-pose vertices are the part's."""
    m, d = model.model, mujoco.MjData(model.model)
    mujoco.mj_setState(m, d, model.base_state, STATE_SPEC)
    mujoco.mj_forward(m, d)
    names = [f"palm{i}" for i in range(len(g2f85.palm))]
    parts = list(g2f85.palm)
    for side in ("left", "right"):
        fp = g2f85.finger_parts(side)
        parts += fp
        names += [f"{side}_finger_geom"] + [f"{side}_link{i}" for i in range(1, len(fp))]
    for part, name in zip(parts, names):
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        mid = m.geom_dataid[i]
        v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
        world = v @ d.geom_xmat[i].reshape(3, 3).T + d.geom_xpos[i]
        assert np.allclose(world.min(0), part.lo, atol=1e-6) and np.allclose(world.max(0), part.hi, atol=1e-6), name


def test_holds_a_box_within_its_opening_through_shaking(box, model):
    g = model.gripper
    T = np.stack([hand_pose(BOX_ACROSS_5CM, [0.0, 0.0, g.tcp_z + dz]) for dz in (0.0, 0.01)])
    with GraspSimulator(box, SPEC, model=model) as sim:
        r = sim.simulate(T)
    assert list(r.status) == ["ok", "ok"]
    assert r.object_in_gripper.all() and r.in_gripper_after_closing.all()
    assert np.all(np.abs(r.final_opening - 0.05) < 1.5e-3)  # the 5 cm side between the pads
    assert np.all(np.isfinite(r.shaking_linear)) and np.all(r.shaking_linear < 0.02)  # held: far less than the 2 cm shake


def test_closes_fully_on_nothing_and_fails(box, model):
    with GraspSimulator(box, SPEC, model=model, early_stop=False) as sim:
        r = sim.simulate(_far_pose()[None])
    assert r.status[0] == "ok" and not r.object_in_gripper[0] and not r.in_gripper_after_closing[0]
    assert r.final_opening[0] < 1e-3  # closed: the pads on each other


def _pad_point_track(model, g) -> tuple[np.ndarray, np.ndarray]:
    """(steps, 3) positions of the pad_path's first point carried by the left pad, and the driver angle, closing on nothing."""
    m, d = model.model, mujoco.MjData(model.model)
    mujoco.mj_setState(m, d, model.initial_states(_far_pose()[None])[0], STATE_SPEC)
    mujoco.mj_forward(m, d)
    pad = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_pad")
    offset = d.geom_xmat[pad].reshape(3, 3).T @ (np.asarray(g.pad_path[0]) - d.geom_xpos[pad])
    track, q = [], []
    for k in range(model.spec.phase_steps[0]):
        d.ctrl[:] = model.controls[k]
        mujoco.mj_step(m, d)
        track.append(d.geom_xpos[pad] + d.geom_xmat[pad].reshape(3, 3) @ offset)  # hand at the origin while closing
        q.append(d.sensordata[SENSOR_LAYOUT["fingers"][0]])
    return np.array(track), np.array(q)


def _distance_to_polyline(p: np.ndarray, line: np.ndarray) -> float:
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def test_pads_move_along_the_recorded_pad_path(model, g2f85):
    """Closing on nothing, the left pad passes through every pad_path point (recorded by menagerie's own actuator)
    and stops at its last one."""
    track, q = _pad_point_track(model, g2f85)
    path = np.asarray(g2f85.pad_path)
    assert q[-1] > 0.75  # the drive went (nearly) through its 0.8 rad range
    for k, p in enumerate(path):
        assert _distance_to_polyline(p, track) < 5e-4, f"pad_path point {k} is off the simulated pad path"
    assert np.linalg.norm(track[-1] - path[-1]) < 1e-3  # closed where the recorded path ends
    # and the simulated path stays near the recorded one everywhere (a 3-point record: the arc's chords, so 4 mm)
    assert max(_distance_to_polyline(p, path) for p in track) < 4e-3


def test_pads_are_geoms_that_never_collide(box, sim_cache):
    for name in ("franka_panda", "umi_gripper", "robotiq_2f85"):
        gm = build_model(box, SimulationSpec(gripper=name), cache_dir=sim_cache)
        m, d = gm.model, mujoco.MjData(gm.model)
        mujoco.mj_setState(m, d, gm.base_state, STATE_SPEC)
        mujoco.mj_forward(m, d)
        g = gm.gripper
        for side in ("left", "right"):
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_pad")
            assert i >= 0 and m.geom_contype[i] == 0 and m.geom_conaffinity[i] == 0, name
            pad = g.pad(side)
            assert np.allclose(d.geom_xpos[i], pad.center, atol=1e-9) and np.allclose(m.geom_size[i], pad.half_extents), name
            pads = d.sensordata[slice(*SENSOR_LAYOUT["pads"])]
            assert np.allclose(pads[:3] if side == "left" else pads[3:], pad.center, atol=1e-9), name


def test_linkage_without_mjcf_is_unsupported(box, sim_cache):
    text = (GRIPPERS_DIR / "robotiq_2f85.yaml").read_text()
    assert "simulation: {model: mjcf" in text
    g = gripper_from_text(text.replace("simulation: {model: mjcf, mjcf: robotiq_2f85_linkage.xml}\n", ""), base_dir=GRIPPERS_DIR)
    with pytest.raises(LinkageSimulationUnsupported):
        build_model(box, SimulationSpec(gripper=g.content_hash()), cache_dir=sim_cache, gripper=g)


def test_missing_linkage_mjcf_file_is_a_spec_error():
    text = (GRIPPERS_DIR / "robotiq_2f85.yaml").read_text().replace("robotiq_2f85_linkage.xml", "no_such.xml")
    with pytest.raises(SpecError, match=r"simulation\.mjcf"):
        gripper_from_text(text, base_dir=GRIPPERS_DIR)


def test_pad_geoms_leave_the_panda_labels_bit_identical(box, sim_cache):
    """The same model without the pad geoms and pad sensors gives bitwise the same labels (franka_panda)."""
    import re

    from graspgrid.simulation.model import GraspModel

    gm = build_model(box, SimulationSpec(), cache_dir=sim_cache)
    xml = re.sub(r'\s*<geom name="(left|right)_pad"[^>]*/>', "", gm.xml)
    xml = re.sub(r'\s*<framepos name="(left|right)_pad_pos"[^>]*/>', "", xml)
    assert xml != gm.xml and "_pad" not in xml
    bare = GraspModel(
        model=mujoco.MjModel.from_xml_string(xml), spec=gm.spec, gripper=gm.gripper, decomposition=gm.decomposition, xml=xml, com=gm.com
    )
    # across the box's 5 cm side, tilted and ever shallower: from held to slipping out to missed
    poses = [
        hand_pose(rot_y(tilt) @ BOX_ACROSS_5CM, [0.0, 0.004 * k, 0.1034 + dz])
        for k, (tilt, dz) in enumerate([(0, 0), (10, 0.01), (20, 0.02), (25, 0.027), (5, 0.031), (0, 0.034), (30, 0.03), (15, 0.04)])
    ]
    T = np.stack(poses)
    with GraspSimulator(box, gm.spec, model=gm) as a, GraspSimulator(box, gm.spec, model=bare) as b:
        ra, rb = a.simulate(T), b.simulate(T)
    assert 0 < ra.succeeded < len(T), "the poses should mix held and lost grasps"
    for name in ("object_in_gripper", "in_gripper_after_closing", "episode_steps", "status"):
        assert np.array_equal(getattr(ra, name), getattr(rb, name)), name
    for name in ("closing_linear", "closing_angular", "shaking_linear", "shaking_angular", "final_opening"):
        assert np.array_equal(getattr(ra, name).view(np.uint64), getattr(rb, name).view(np.uint64)), name
