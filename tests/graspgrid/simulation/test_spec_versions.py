"""Simulation spec versions: stored version-1 and -2 specs stay readable and keep their hashes; version 3
names the gripper's geometry (its content hash), so two grippers of one name never share a spec hash."""

import pytest

from graspgrid.errors import SpecError
from graspgrid.grippers.description import franka_panda_boxes
from graspgrid.simulation.spec import SIM_SPEC_VERSION, V2_FIELDS, SimulationSpec, sim_spec_hash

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


# The default spec of version 2 exactly as results stored it: version 1's fields plus the contact model.
V2_DEFAULT = {**{k: v for k, v in V1_DEFAULT.items() if k != "version"}, **V2_FIELDS, "version": 2}


def test_version_2_spec_round_trips_with_its_hash():
    spec = SimulationSpec.from_dict(V2_DEFAULT)
    assert spec.version == 2 and spec.to_dict() == V2_DEFAULT and "gripper_hash" not in spec.to_dict()
    assert spec.content_hash() == "d599d5eee5a18df0"  # the hash version-2 results are named by
    assert sim_spec_hash(V2_DEFAULT) == "d599d5eee5a18df0"
    assert spec.with_timestep(0.001).version == 2
    with pytest.raises(SpecError, match="version-2 simulation spec has no fields"):
        SimulationSpec.from_dict({**V2_DEFAULT, "gripper_hash": "0123456789abcdef"})


def test_current_version_is_the_default_and_names_the_gripper_geometry():
    spec = SimulationSpec()
    assert spec.version == SIM_SPEC_VERSION == 3
    assert spec.gripper_hash == spec.to_dict()["gripper_hash"] and len(spec.gripper_hash) == 16
    assert SimulationSpec.from_dict(spec.to_dict()) == spec
    hashes = {spec.content_hash(), SimulationSpec.from_dict(V1_DEFAULT).content_hash(), SimulationSpec.from_dict(V2_DEFAULT).content_hash()}
    assert len(hashes) == 3


def test_same_name_other_geometry_gets_another_hash():
    """Two descriptions named alike (a built-in's name, or one uploaded twice with edits) never share a spec hash."""
    from dataclasses import replace

    boxes = franka_panda_boxes()
    wider = replace(boxes, hand_mass=boxes.hand_mass * 2)  # same name, other description
    a, b = boxes.content_hash(), wider.content_hash()  # their ids, were they uploaded
    assert a != b
    sa, sb = SimulationSpec(gripper=a), SimulationSpec(gripper=b)
    assert sa.content_hash() != sb.content_hash()
    assert (sa.gripper_hash, sb.gripper_hash) == (a, b)


def test_stale_gripper_hash_is_refused_naming_the_field():
    d = SimulationSpec().to_dict()  # franka_panda's geometry hash
    with pytest.raises(SpecError, match=r"gripper_hash: .* is not the content hash of gripper 'franka_panda_boxes'"):
        SimulationSpec.from_dict({**d, "gripper": "franka_panda_boxes"})
    d.pop("gripper_hash")  # dropped: filled in from the gripper named
    assert SimulationSpec.from_dict({**d, "gripper": "franka_panda_boxes"}).gripper_hash == franka_panda_boxes().content_hash()
    with pytest.raises(SpecError, match="unknown gripper 'nope'"):
        SimulationSpec(gripper="nope")


def test_version_1_cannot_carry_newer_fields():
    with pytest.raises(SpecError, match="version-1"):
        SimulationSpec.from_dict({**V1_DEFAULT, "condim": 4})
    with pytest.raises(SpecError, match="version"):
        SimulationSpec.from_dict({**V1_DEFAULT, "version": 7})
    with pytest.raises(SpecError, match="version-1 simulation spec has no fields"):
        SimulationSpec.from_dict({**V1_DEFAULT, "gripper_hash": "0123456789abcdef"})
