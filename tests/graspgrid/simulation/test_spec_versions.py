"""Simulation spec versions: a stored version-1 spec stays readable and keeps its hash."""

import pytest

from graspgrid.errors import SpecError
from graspgrid.simulation.spec import SIM_SPEC_VERSION, V2_FIELDS, SimulationSpec

# The default spec of version 1 exactly as results stored it (ChunkMeta.simulation_spec).
V1_DEFAULT = {
    "timestep": 0.002,
    "density": 150.0,
    "friction": 1.0,
    "cone": "elliptic",
    "grasp_force": 70.0,
    "closing_speed": 0.2,
    "solref_timeconst": 0.006,
    "solref_dampratio": 1.0,
    "solimp_dmin": 0.99,
    "solimp_dmax": 0.995,
    "solimp_width": 0.001,
    "finger_armature": 0.5,
    "hand_armature_linear": 5.0,
    "hand_armature_angular": 0.5,
    "hand_servo_frequency": 40.0,
    "gripper": "franka_panda",
    "close_duration": 0.3,
    "linear_shake_amplitude": 0.02,
    "linear_shake_frequency": 4.0,
    "linear_shake_cycles": 2,
    "angular_shake_amplitude": 0.4,
    "angular_shake_frequency": 4.0,
    "angular_shake_cycles": 2,
    "max_linear_speed": 50.0,
    "max_angular_speed": 1000.0,
    "decomposition": {
        "threshold": 0.05,
        "max_convex_hull": 32,
        "preprocess_mode": "auto",
        "preprocess_resolution": 40,
        "resolution": 1000,
        "mcts_nodes": 20,
        "mcts_iterations": 60,
        "mcts_max_depth": 2,
        "max_ch_vertex": 64,
        "seed": 0,
        "convex_tolerance": 0.01,
    },
    "version": 1,
}


def test_version_1_spec_round_trips_with_its_hash():
    spec = SimulationSpec.from_dict(V1_DEFAULT)
    assert spec.version == 1 and spec.to_dict() == V1_DEFAULT
    assert spec.content_hash() == "5a0cf436d124171d"  # the hash version-1 results are named by
    assert all(getattr(spec, k) == v for k, v in V2_FIELDS.items())  # read with version 1's contact model
    assert spec.with_timestep(0.001).version == 1


def test_current_version_is_the_default_and_differs():
    spec = SimulationSpec()
    assert spec.version == SIM_SPEC_VERSION == 2
    assert SimulationSpec.from_dict(spec.to_dict()) == spec
    assert spec.content_hash() != SimulationSpec.from_dict(V1_DEFAULT).content_hash()


def test_version_1_cannot_carry_newer_fields():
    with pytest.raises(SpecError, match="version-1"):
        SimulationSpec.from_dict({**V1_DEFAULT, "condim": 4})
    with pytest.raises(SpecError, match="version"):
        SimulationSpec.from_dict({**V1_DEFAULT, "version": 7})
