"""EvaluationSpec and EvaluationJobSpec: round trips, content hashes, validation naming the field, stored forms."""

from __future__ import annotations

import json
import math
import pickle
from dataclasses import replace

import numpy as np
import pytest

from graspgrid.errors import ChunkRangeError, SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.scoring.evaluation_spec import EVAL_JOB_VERSION, EvaluationJobSpec, EvaluationSpec, RobustSpec
from graspgrid.scoring.metrics import OMEGA_GRASPGRID_V1, OMEGA_PAPER
from graspgrid.simulation.spec import SimulationSpec

FULL = EvaluationSpec(
    sampler="antipodal",
    params={"alpha": "pi/6", "s_min": -0.01, "qmc": "sobol"},
    n=2500,
    chunk_samples=1000,
    seed=7,
    eps=(0.1, 0.2, 0.3),
    robust=RobustSpec(eps=0.25, gamma=0.3),
    missed_k=4,
    checkpoints=9,
    simulate=True,
    gripper="franka_panda",
)


def test_defaults_and_parsing():
    s = EvaluationSpec(sampler="approach", n=10, params={"alpha": "pi/2", "beta": 0})
    assert s.eps is None and s.chunk_samples == 1000 and s.seed == 0 and s.robust is None
    assert s.missed_k == 20 and s.checkpoints == 12 and s.simulate is None and s.gripper == "franka_panda"
    assert s.params == {"alpha": math.pi / 2, "beta": 0.0} and isinstance(s.params["beta"], float)
    assert s.gripper_description().name == "franka_panda"
    # numpy scalars and arrays are accepted and stored as Python numbers
    t = EvaluationSpec(sampler="uniform", n=np.int64(5), seed=np.int64(3), eps=np.array([0.1, 0.2]))
    assert type(t.n) is int and type(t.seed) is int and t.eps == (0.1, 0.2) and all(type(e) is float for e in t.eps)


def test_round_trip_and_pickle():
    for spec in (FULL, EvaluationSpec(sampler="uniform", n=1), EvaluationSpec(sampler="zhou", n=3, simulate=False)):
        d = spec.to_dict()
        again = EvaluationSpec.from_dict(json.loads(json.dumps(d)))
        assert again == spec and again.to_dict() == d and again.content_hash() == spec.content_hash()
        assert pickle.loads(pickle.dumps(spec)) == spec
    assert FULL.to_dict()["robust"] == {"eps": 0.25, "gamma": 0.3}


def test_frozen():
    with pytest.raises(AttributeError):
        FULL.n = 3
    with pytest.raises(TypeError, match="read-only"):
        FULL.params["alpha"] = 1.0
    assert hash(FULL) == hash(replace(FULL))


def test_hash_is_stable_and_every_field_changes_it():
    h = FULL.content_hash()
    assert len(h) == 16 and int(h, 16) >= 0
    assert EvaluationSpec.from_dict(FULL.to_dict()).content_hash() == h
    # same values written differently: same spec
    same = replace(
        FULL, params={"qmc": "sobol", "s_min": -0.01, "alpha": math.pi / 6}, eps=[0.1, 0.2, 0.3], robust={"eps": 0.25, "gamma": 0.3}
    )
    assert same == FULL and same.content_hash() == h
    changes = dict(
        sampler=dict(sampler="uniform", params={}),
        params=dict(params={"alpha": 0.5}),
        n=dict(n=2501),
        chunk_samples=dict(chunk_samples=999),
        seed=dict(seed=8),
        eps=dict(eps=(0.1, 0.2)),
        robust=dict(robust=None),
        robust_eps=dict(robust=RobustSpec(eps=0.26, gamma=0.3)),
        robust_gamma=dict(robust=RobustSpec(eps=0.25, gamma=0.31)),
        missed_k=dict(missed_k=5),
        checkpoints=dict(checkpoints=10),
        simulate=dict(simulate=False),
        simulate_none=dict(simulate=None),
        omega=dict(omega="graspgrid-v1"),
        omega_number=dict(omega=20.0),
    )
    hashes = {name: replace(FULL, **kw).content_hash() for name, kw in changes.items()}
    assert h not in hashes.values() and len(set(hashes.values())) == len(hashes), hashes


def second_gripper(monkeypatch) -> str:
    """The name of a built-in gripper other than franka_panda."""
    from graspgrid.grippers import builtin_names

    return next(n for n in builtin_names() if n != "franka_panda")


def test_the_gripper_is_part_of_the_spec(monkeypatch):
    name = second_gripper(monkeypatch)
    other = replace(FULL, gripper=name, gripper_hash="")
    assert other.content_hash() != FULL.content_hash() and other.to_dict()["gripper"] == name
    with pytest.raises(SpecError, match="unknown gripper 'no_such_gripper'"):
        replace(FULL, gripper="no_such_gripper", gripper_hash="")


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("sampler", "gaussian", "unknown sampler 'gaussian'"),
        ("sampler", 3, "sampler must be a name"),
        ("params", {"beta": 0}, "no parameter"),
        ("params", {"alpha": "__import__('os')"}, "parameter 'alpha'"),
        ("params", ["alpha"], "params must be an object"),
        ("n", 0, r"n \(feasible samples\) must be in \[1, 10,000,000\]"),
        ("n", 10_000_001, r"n \(feasible samples\)"),
        ("n", 2.5, r"n \(feasible samples\) must be an integer"),
        ("n", True, r"n \(feasible samples\) must be an integer"),
        ("chunk_samples", 0, "chunk_samples must be in"),
        ("seed", -1, "seed must be in"),
        ("eps", [], "eps needs 1 to 16 radii"),
        ("eps", [0.1] * 17, "eps needs 1 to 16 radii"),
        ("eps", [-0.1], r"eps must be in \[0, 10\)"),
        ("eps", [10.0], r"eps must be in \[0, 10\)"),
        ("eps", [float("nan")], "eps must be a finite number"),
        ("eps", "0.1", "eps must be a list"),
        ("robust", {"eps": 0.1, "gamma": 2}, r"robust.gamma must be in \[0, 1\]"),
        ("robust", {"eps": -1}, "robust.eps must be in"),
        ("robust", {"gamma": 0.5}, "robust.eps is required"),
        ("robust", {"eps": 0.1, "delta": 1}, "robust has unknown fields"),
        ("missed_k", 10_001, "missed_k must be in"),
        ("checkpoints", 0, "checkpoints must be in"),
        ("simulate", "yes", "simulate must be true, false or null"),
        ("gripper", "no_such_gripper", "unknown gripper 'no_such_gripper'"),
        ("gripper", None, "gripper must be a name"),
    ],
)
def test_validation_names_the_field(field, value, match):
    kw = {"sampler": "antipodal", "n": 10, field: value}
    with pytest.raises(SpecError, match=match):
        EvaluationSpec(**kw)


def test_from_dict_is_strict():
    d = FULL.to_dict()
    with pytest.raises(SpecError, match="version"):
        EvaluationSpec.from_dict({**d, "version": 99})
    with pytest.raises(SpecError, match=r"unknown evaluation spec fields: \['budget'\]"):
        EvaluationSpec.from_dict({**d, "budget": 3})
    with pytest.raises(SpecError, match=r"lacks \['n'\]"):
        EvaluationSpec.from_dict({k: v for k, v in d.items() if k != "n"})


def test_chunks():
    s = EvaluationSpec(sampler="uniform", n=2500, chunk_samples=1000)
    assert s.num_sample_chunks == 3 and [s.samples_in_chunk(k) for k in range(3)] == [1000, 1000, 500]
    for k in (-1, 3, 1.0):
        with pytest.raises(ChunkRangeError):
            s.samples_in_chunk(k)


def _job(**kw) -> EvaluationJobSpec:
    base = dict(
        evaluation=FULL,
        object_id="ab" * 8,
        reference_job_id="cd" * 16,
        grid=GridSpec(step=0.02, so3_level=0, chunk_size=4096),
        simulation=SimulationSpec(),
    )
    return EvaluationJobSpec(**{**base, **kw})


def test_job_spec_round_trip_and_checks():
    job = _job()
    d = job.to_dict()
    assert d["kind"] == "evaluation" and d["version"] == EVAL_JOB_VERSION and d["evaluation"] == FULL.to_dict()
    again = EvaluationJobSpec.from_dict(json.loads(json.dumps(d)))
    assert again == job and again.content_hash() == job.content_hash() and again.num_sample_chunks == 3
    assert EvaluationJobSpec.from_dict(job) is job
    with pytest.raises(SpecError, match="simulate: reference job"):
        _job(simulation=None)
    with pytest.raises(SpecError, match="simulation: an evaluation that does not simulate"):
        _job(evaluation=replace(FULL, simulate=False))
    with pytest.raises(SpecError, match="simulate must be true or false in a job"):
        _job(evaluation=replace(FULL, simulate=None))
    with pytest.raises(SpecError, match="not an evaluation job spec"):
        EvaluationJobSpec.from_dict({**d, "kind": "grid"})
    with pytest.raises(SpecError, match="version 7"):
        EvaluationJobSpec.from_dict({**d, "version": 7})
    with pytest.raises(SpecError, match="lacks field 'evaluation'"):
        EvaluationJobSpec.from_dict({k: v for k, v in d.items() if k != "evaluation"})


def test_job_spec_gripper_must_be_the_references(monkeypatch):
    name = second_gripper(monkeypatch)
    with pytest.raises(SpecError, match=f"gripper: the evaluation names '{name}'"):
        _job(evaluation=replace(FULL, gripper=name, gripper_hash=""))


def test_reads_the_flat_stored_form_of_version_1():
    """An evaluation job a ledger already holds (flat fields, no version) reads as the same spec."""
    grid = GridSpec(step=0.02, so3_level=0, chunk_size=4096)
    stored = {
        "kind": "evaluation",
        "object_id": "ab" * 8,
        "reference_job_id": "cd" * 16,
        "grid": grid.to_dict(),
        "sampler": "antipodal",
        "params": {"alpha": math.pi / 6, "s_min": -0.01, "qmc": "sobol"},
        "seed": 7,
        "n": 2500,
        "chunk_samples": 1000,
        "num_sample_chunks": 3,
        "eps": [0.1, 0.2, 0.3],
        "robust": {"eps": 0.25, "gamma": 0.3},
        "missed_k": 4,
        "checkpoints": 9,
        "simulation": SimulationSpec().to_dict(),
    }
    job = EvaluationJobSpec.from_dict(stored)
    assert job == _job(evaluation=replace(FULL, omega=OMEGA_GRASPGRID_V1))  # stored before omega: graspgrid-v1
    assert job.num_sample_chunks == stored["num_sample_chunks"]
    unsimulated = EvaluationJobSpec.from_dict({**stored, "simulation": None})
    assert unsimulated.evaluation.simulate is False and unsimulated.simulation is None
    with pytest.raises(SpecError, match="lacks field 'seed'"):
        EvaluationJobSpec.from_dict({k: v for k, v in stored.items() if k != "seed"})


def test_omega_field_and_the_version_1_stored_form():
    """New specs default to the paper's omega (version 2); a version-1 dict means graspgrid-v1 and keeps its hash."""
    assert FULL.omega == OMEGA_PAPER and FULL.to_dict()["version"] == 2 and FULL.to_dict()["omega"] == OMEGA_PAPER
    v1 = replace(FULL, omega="graspgrid-v1")
    d1 = v1.to_dict()
    assert v1.omega == OMEGA_GRASPGRID_V1 and d1["version"] == 1 and "omega" not in d1
    again = EvaluationSpec.from_dict(json.loads(json.dumps(d1)))
    assert again == v1 and again.content_hash() == v1.content_hash()
    # the dict a ledger stored before omega existed: exactly the version-1 form, so the same hash
    stored = {k: v for k, v in d1.items() if k != "param_labels"}  # display fields are not hashed
    assert EvaluationSpec.from_dict(stored).content_hash() == _hash_of(stored)
    with pytest.raises(SpecError, match="version-1 evaluation spec has no field omega"):
        EvaluationSpec.from_dict({**d1, "omega": OMEGA_PAPER})
    assert EvaluationSpec.from_dict({k: v for k, v in FULL.to_dict().items() if k != "version"}) == FULL
    for bad in (0, -3.0, "half", None, float("nan")):
        with pytest.raises(SpecError, match="omega"):
            replace(FULL, omega=bad)
    job = _job(evaluation=v1)
    assert EvaluationJobSpec.from_dict(json.loads(json.dumps(job.to_dict()))) == job


def _hash_of(d: dict) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


def test_a_stored_gripper_hash_is_checked_not_dropped():
    from graspgrid.scoring.evaluation_spec import EvaluationSpec

    d = EvaluationSpec(sampler="uniform", n=10).to_dict()
    assert EvaluationSpec.from_dict(d).to_dict() == d  # its own hash reads back
    with pytest.raises(SpecError, match="gripper_hash"):
        EvaluationSpec.from_dict({**d, "gripper_hash": "0" * 16})
