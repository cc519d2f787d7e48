import pytest

from graspgrid.errors import SpecError
from graspgrid.simulation.spec import DecompositionSpec, SimulationSpec


def test_defaults_are_documented_values():
    s = SimulationSpec()
    assert s.grasp_force == 70.0 and s.friction == 1.0 and s.density == 150.0
    assert s.solref_timeconst >= 2 * s.timestep
    n_close, n_lin, n_ang = s.phase_steps
    assert n_close == round(s.close_duration / s.timestep)
    assert s.total_steps == n_close + n_lin + n_ang
    assert s.duration == pytest.approx(s.close_duration + s.linear_shake_duration + s.angular_shake_duration)


def test_round_trip_and_hash():
    s = SimulationSpec(density=300.0, decomposition=DecompositionSpec(threshold=0.1))
    d = s.to_dict()
    assert SimulationSpec.from_dict(d) == s
    assert SimulationSpec.from_dict(d).content_hash() == s.content_hash()
    assert s.content_hash() != SimulationSpec().content_hash()
    assert SimulationSpec().content_hash() == SimulationSpec().content_hash()
    assert len(s.content_hash()) == 16
    # decomposition settings are part of the physics
    assert SimulationSpec(decomposition=DecompositionSpec(seed=1)).content_hash() != SimulationSpec().content_hash()


def test_with_timestep():
    s = SimulationSpec().with_timestep(0.001)
    assert s.timestep == 0.001 and s.total_steps == 2 * SimulationSpec().total_steps


@pytest.mark.parametrize(
    "kw",
    [
        {"timestep": 0.0},
        {"timestep": float("nan")},
        {"density": -1.0},
        {"friction": 10.0},
        {"grasp_force": 0.0},
        {"solref_timeconst": 0.003},  # < 2 * timestep
        {"linear_shake_cycles": 1.5},
        {"angular_shake_amplitude": 3.0},
        {"solimp_dmax": 0.5},
        {"density": True},
    ],
)
def test_out_of_bounds_raise_spec_error(kw):
    with pytest.raises(SpecError):
        SimulationSpec(**kw)


@pytest.mark.parametrize("kw", [{"threshold": 0.0}, {"max_convex_hull": 0}, {"preprocess_mode": "x"}, {"seed": -1}])
def test_decomposition_bounds(kw):
    with pytest.raises(SpecError):
        DecompositionSpec(**kw)


def test_from_dict_rejects_unknown_fields():
    d = SimulationSpec().to_dict()
    d["gravity"] = 9.81
    with pytest.raises(SpecError):
        SimulationSpec.from_dict(d)
    d = SimulationSpec().to_dict()
    d["version"] = 99
    with pytest.raises(SpecError):
        SimulationSpec.from_dict(d)
