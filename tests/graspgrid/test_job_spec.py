"""graspgrid.job_spec: one typed grid job spec whose stored form is the one jobs always had."""

from __future__ import annotations

import hashlib
import json

import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.job_spec import GridJobSpec, job_spec_from_dict
from graspgrid.simulation.spec import SimulationSpec, build_sim_spec

OID = "0123456789abcdef"


def legacy_dict(object_id, grid: GridSpec, simulation: dict | None, include_rejected: bool) -> dict:
    """How scheduler.jobs built the stored spec before GridJobSpec (the ledger holds these)."""
    return {"object_id": object_id, "grid": grid.to_dict(), "simulation": simulation, "include_rejected": bool(include_rejected)}


@pytest.mark.parametrize("gripper", ["franka_panda", "robotiq_2f85"])
@pytest.mark.parametrize("sim", [None, {}, {"linear_shake_cycles": 3}])
@pytest.mark.parametrize("rejected", [False, True])
def test_stored_form_and_hashes_are_the_old_ones(gripper, sim, rejected):
    spec = GridJobSpec.from_request(
        OID, step=0.02, so3_level=1, chunk_size=4096, gripper=gripper, simulation=sim, include_rejected=rejected
    )
    grid = GridSpec(step=0.02, so3_level=1, chunk_size=4096, gripper=gripper)
    old_sim = None if sim is None else build_sim_spec({**sim, "gripper": gripper}).to_dict()
    old = legacy_dict(OID, grid, old_sim, rejected)
    assert spec.to_dict() == old
    assert spec.request_hash() == hashlib.sha256(json.dumps(old, sort_keys=True).encode()).hexdigest()
    assert GridJobSpec.from_dict(old) == spec and job_spec_from_dict(old) == spec
    assert spec.simulation_hash() == ("none" if sim is None else SimulationSpec.from_dict(old_sim).content_hash())


def test_stored_legacy_versions_read_back_to_the_same_dict():
    """A grid stored without so3_convention (legacy) and a version-2 simulation spec keep their stored form."""
    grid = GridSpec(step=0.02, so3_level=0, chunk_size=256, so3_convention="legacy").to_dict()
    assert "so3_convention" not in grid
    v2 = {k: v for k, v in SimulationSpec().to_dict().items() if k != "gripper_hash"} | {"version": 2}
    stored = legacy_dict(OID, GridSpec.from_dict(grid), v2, False)
    assert GridJobSpec.from_dict(stored).to_dict() == stored


def test_bad_specs_name_the_field():
    with pytest.raises(SpecError, match=r"simulation\.gripper"):
        GridJobSpec.from_request(OID, step=0.02, so3_level=1, gripper="franka_panda", simulation={"gripper": "robotiq_2f85"})
    with pytest.raises(SpecError, match="step"):
        GridJobSpec.from_request(OID, step=float("nan"), so3_level=1)
    with pytest.raises(SpecError, match="missing field 'grid'"):
        GridJobSpec.from_dict({"object_id": OID})
    with pytest.raises(SpecError, match="object_id"):
        GridJobSpec(object_id="", grid=GridSpec())
    with pytest.raises(SpecError, match="not a grid job spec"):
        GridJobSpec.from_dict({"kind": "evaluation"})


def test_job_spec_from_dict_reads_both_kinds():
    assert isinstance(job_spec_from_dict(legacy_dict(OID, GridSpec(), None, False)), GridJobSpec)
    with pytest.raises(SpecError, match="evaluation"):  # read by EvaluationJobSpec, which names what is missing
        job_spec_from_dict({"kind": "evaluation"})
