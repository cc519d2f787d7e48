"""The grasp job's pure parts: the spec (bounds, stored form), the stop rule, the diverse selection."""

from __future__ import annotations

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.scoring.grasp_job import GraspJobSpec, select_diverse, stop_reason
from graspgrid.scoring.metrics import OMEGA_PAPER, rho


def test_the_spec_round_trips_and_derives_its_batches():
    s = GraspJobSpec(object_id="o", n=30, budget_s=12.5, batch=16, seed=2)
    assert s.max_sims == 1500 and s.num_batches == 94 and s.batch_size(93) == 1500 - 93 * 16 and s.batch_size(94) == 0
    d = s.to_dict()
    assert d["kind"] == "grasps" and GraspJobSpec.from_dict(d) == s and GraspJobSpec.from_dict(d).content_hash() == s.content_hash()
    with pytest.raises(SpecError, match="unknown fields"):
        GraspJobSpec.from_dict({**d, "colour": 1})
    with pytest.raises(SpecError, match="unknown adaptive-sampler parameters"):
        GraspJobSpec(object_id="o", n=3, budget_s=1, params={"temperature": 1})
    with pytest.raises(SpecError, match="gripper"):
        GraspJobSpec(object_id="o", n=3, budget_s=1, gripper="no_such_gripper")


def test_the_stop_rule():
    s = GraspJobSpec(object_id="o", n=10, budget_s=5.0, batch=8, max_sims=40)  # 5 batches at most
    assert stop_reason(s, 0, held=3, cpu_s=1.0, batch_sims=8) is None
    assert stop_reason(s, 1, held=10, cpu_s=1.0, batch_sims=8) == "held"
    assert stop_reason(s, 1, held=9, cpu_s=5.0, batch_sims=8) == "budget"
    assert stop_reason(s, 4, held=9, cpu_s=1.0, batch_sims=8) == "sims"
    assert stop_reason(s, 2, held=9, cpu_s=1.0, batch_sims=0) == "exhausted"
    assert stop_reason(s, 2, held=10, cpu_s=9.0, batch_sims=8) == "held", "n held wins over the budget"


def test_select_diverse_takes_held_poses_only_farthest_first():
    rng = np.random.default_rng(0)
    t = rng.uniform(-0.05, 0.05, (40, 3))
    q = rng.normal(size=(40, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ok = rng.uniform(size=40) < 0.5
    rows = select_diverse(t, q, ok, 5, omega=OMEGA_PAPER)
    held = np.flatnonzero(ok)
    assert len(rows) == 5 and ok[rows].all() and rows[0] == held[0] and len(set(rows.tolist())) == 5
    # the second pick is the held pose farthest from the first
    assert rows[1] == held[np.argmax(rho(t[held], q[held], t[rows[0]], q[rows[0]], omega=OMEGA_PAPER))]
    assert sorted(select_diverse(t, q, ok, 1000).tolist()) == held.tolist(), "fewer held than n: all of them"
    assert len(select_diverse(t, q, np.zeros(40, bool), 5)) == 0
