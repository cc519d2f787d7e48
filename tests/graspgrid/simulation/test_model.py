import mujoco
import numpy as np

from graspgrid.geometry.transforms import matrix_to_quat
from graspgrid.grippers.builtins import franka_panda
from graspgrid.simulation.model import SENSOR_LAYOUT, STATE_SPEC, build_model
from graspgrid.simulation.spec import SimulationSpec

from .conftest import BOX_ACROSS_5CM, TCP_Z, hand_pose


def _geom(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)


def test_model_geometry_is_the_gripper_description(box, sim_cache):
    g = franka_panda()
    gm = build_model(box, cache_dir=sim_cache)
    m, d = gm.model, mujoco.MjData(gm.model)
    mujoco.mj_forward(m, d)
    for b, name in [(g.palm[0], "palm0"), (g.left_finger, "left_finger_geom"), (g.right_finger, "right_finger_geom")]:
        i = _geom(m, name)
        if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_MESH:  # convex parts: the mesh's vertices are the part's
            mid = m.geom_dataid[i]
            v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
            world = v @ d.geom_xmat[i].reshape(3, 3).T + d.geom_xpos[i]  # open fingers, hand at the origin
            assert np.allclose(world.min(0), b.lo, atol=1e-6) and np.allclose(world.max(0), b.hi, atol=1e-6), name
        else:
            assert np.allclose(m.geom_size[i], b.half_extents)
            assert np.allclose(d.geom_xpos[i], b.center)  # open fingers, hand at the origin
    for side in ("left", "right"):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, side)
        assert np.allclose(m.jnt_range[j], [0.0, g.finger_travel])
    assert np.allclose(m.opt.gravity, 0.0)
    assert m.opt.timestep == SimulationSpec().timestep
    # the motors push with the grasp force
    assert np.allclose(m.actuator_gear[:2, 0], SimulationSpec().grasp_force)


def test_fingers_close_to_travel(box, sim_cache):
    """Fully closed (joint at travel) the pads meet: opening max_opening - 2 * travel = 0."""
    g = franka_panda()
    assert abs(g.max_opening - 2 * g.finger_travel) < 3e-4  # the real fingers' inner faces: 0.13 mm inside the stroke


def test_object_mass_uses_spec_density(box, sim_cache):
    gm = build_model(box, SimulationSpec(density=300.0), cache_dir=sim_cache)
    b = mujoco.mj_name2id(gm.model, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert np.isclose(gm.model.body_mass[b], 300.0 * 0.05 * 0.05 * 0.10, rtol=1e-6)


def test_grasp_pose_enters_as_state(box, sim_cache):
    gm = build_model(box, cache_dir=sim_cache)
    T = hand_pose(BOX_ACROSS_5CM, [0.001, 0.002, TCP_Z])
    s = gm.initial_states(np.stack([T, np.eye(4)]))
    assert s.shape == (2, gm.nstate)
    m, d = gm.model, mujoco.MjData(gm.model)
    mujoco.mj_setState(m, d, s[0], STATE_SPEC)
    mujoco.mj_forward(m, d)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    Tinv = np.linalg.inv(T)
    assert np.allclose(d.xpos[b], Tinv[:3, 3])
    assert np.allclose(d.xmat[b].reshape(3, 3), Tinv[:3, :3])
    pos = d.sensordata[slice(*SENSOR_LAYOUT["pos"])]
    assert np.allclose(pos, [0.001, 0.002, TCP_Z])  # the box's COM is its origin
    assert np.allclose(np.abs(d.sensordata[slice(*SENSOR_LAYOUT["quat"])]), np.abs(matrix_to_quat(BOX_ACROSS_5CM)))


def test_controls_follow_the_protocol():
    from graspgrid.simulation.model import _controls

    spec = SimulationSpec()
    n_close, n_lin, _n_ang = spec.phase_steps

    class _M:
        nu = 4

    u = _controls(spec, _M())
    assert u.shape == (spec.total_steps, 4)
    assert np.all(u[:, :2] == 1.0)
    assert np.all(u[:n_close, 2:] == 0.0)
    lin = u[n_close : n_close + n_lin, 2]
    assert np.isclose(lin.max(), spec.linear_shake_amplitude, rtol=1e-3) and lin.min() == 0.0
    assert np.all(u[n_close : n_close + n_lin, 3] == 0.0)
    ang = u[n_close + n_lin :, 3]
    assert np.isclose(ang.max(), spec.angular_shake_amplitude, rtol=1e-3)
    assert np.all(u[n_close + n_lin :, 2] == 0.0)
