"""The adaptive sampler: determinism, the samplers' interface, its screens, bad input (builtin box, small n)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.samplers import draw_feasible
from graspgrid.samplers.adaptive import EPS_20, OMEGA_PAPER, AdaptiveSampler, RhoSet, rho, run_adaptive


@pytest.fixture(scope="module")
def scattered(box, panda):
    from graspgrid.filtering import make_filter

    return make_filter(box, panda, poses="scattered")


@pytest.fixture(scope="module")
def simulator(box):
    from graspgrid.simulation.rollout import GraspSimulator

    sim = GraspSimulator(box, None)
    yield sim
    sim.close()


def mujoco(simulator):
    from graspgrid.geometry.transforms import poses_to_matrices

    return lambda t, q: simulator.simulate(poses_to_matrices(t, q)).object_in_gripper


def run(box, panda, scattered, simulate, *, seed=0, batch=30, sims=60, **params):
    s = AdaptiveSampler(box, panda, np.random.default_rng(seed), **params)
    return s, run_adaptive(s, scattered, simulate, sims=sims, batch=batch)


def test_same_seed_and_batch_give_the_same_grasps_and_labels(box, panda, scattered, simulator):
    """Real MuJoCo labels: a rerun (fresh sampler, same seed and batch size) simulates the same poses in order."""
    _, a = run(box, panda, scattered, mujoco(simulator))
    _, b = run(box, panda, scattered, mujoco(simulator))
    assert len(a.success) == 60 and a.held > 0, "the box has held grasps; the second batch must use them"
    assert a.local.any(), "after a held grasp, part of the batch comes from local moves"
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.quats, b.quats)
    np.testing.assert_array_equal(a.success, b.success)
    _, c = run(box, panda, scattered, mujoco(simulator), seed=1)
    assert not np.array_equal(a.positions, c.positions)


def _label(t, q):
    """A deterministic stand-in label for the loop-only tests: 'held' iff the hand's approach axis is near horizontal."""
    from graspgrid.geometry.transforms import quat_to_matrix

    return np.abs(quat_to_matrix(q)[:, 2, 2]) < 0.5


def test_labels_steer_the_next_batch_and_batches_are_spread(box, panda, scattered):
    s, r = run(box, panda, scattered, _label, batch=40, sims=200)
    assert len(r.success) == 200 and r.stop == "sims"
    # the loop learns: later batches hold more often than the first (all-explorer) batch
    first = r.batches[0]["batch_held"] / r.batches[0]["batch_sims"]
    later = np.mean([b["batch_held"] / b["batch_sims"] for b in r.batches[2:]])
    assert later > first
    # repulsion: no two poses of one batch are within repulsion·ε, and none within it of an earlier simulation
    a = 0
    for b in r.batches:
        t, q = r.positions[a : a + b["batch_sims"]], r.quats[a : a + b["batch_sims"]]
        d = rho(t[:, None], q[:, None], t[None], q[None], OMEGA_PAPER)
        np.fill_diagonal(d, np.inf)
        assert d.min() >= s.repulsion * s.eps
        if a:
            prev = rho(t[:, None], q[:, None], r.positions[None, :a], r.quats[None, :a], OMEGA_PAPER)
            assert prev.min() >= s.repulsion * s.eps
        a += b["batch_sims"]
    assert sum(b["propose_cpu_s"] + b["sim_cpu_s"] + b["observe_cpu_s"] for b in r.batches) > 0


def test_held_and_caller_stops(box, panda, scattered):
    s = AdaptiveSampler(box, panda, np.random.default_rng(0))
    r = run_adaptive(s, scattered, _label, sims=10_000, batch=25, held=30)
    assert r.stop == "held" and r.held >= 30 and len(r.success) < 10_000
    s = AdaptiveSampler(box, panda, np.random.default_rng(0))
    r = run_adaptive(s, scattered, _label, sims=10_000, batch=25, progress=lambda run: len(run.batches) == 2)
    assert r.stop == "caller" and len(r.batches) == 2


def test_interface_parity_with_the_paper_samplers(box, panda, scattered):
    from graspgrid.samplers import make_sampler

    s = AdaptiveSampler(box, panda, np.random.default_rng(3))
    ref = make_sampler("antipodal", box, panda, seed=3)
    assert isinstance(s.name, str) and isinstance(s.PARAMS, tuple) and "qmc" in s.PARAMS
    assert set(s.params) == set(s.PARAMS)
    for sampler in (s, ref):
        t, q, drawn = sampler.candidates(64)
        assert t.ndim == 2 and t.shape[1] == 3 and q.shape == (len(t), 4) and drawn == 64
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    r = draw_feasible(AdaptiveSampler(box, panda, np.random.default_rng(3)), scattered, 50)
    r2 = draw_feasible(AdaptiveSampler(box, panda, np.random.default_rng(3)), scattered, 50)
    assert r.positions.shape == (50, 3)
    np.testing.assert_array_equal(r.positions, r2.positions)
    # qmc reaches every stream and stays deterministic
    a = AdaptiveSampler(box, panda, np.random.default_rng(3), qmc="sobol").candidates(32)[0]
    b = AdaptiveSampler(box, panda, np.random.default_rng(3), qmc="sobol").candidates(32)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, AdaptiveSampler(box, panda, np.random.default_rng(3)).candidates(32)[0])
    with pytest.raises(SpecError, match="qmc"):
        AdaptiveSampler(box, panda, np.random.default_rng(0), qmc="lattice")


def test_omega_and_eps_match_the_metrics():
    from graspgrid.scoring.metrics import OMEGA_PAPER as METRICS_OMEGA
    from graspgrid.scoring.metrics import mm_deg
    from graspgrid.scoring.metrics import rho as metrics_rho

    assert OMEGA_PAPER == METRICS_OMEGA and math.isclose(EPS_20, mm_deg(20.0, METRICS_OMEGA))
    rng = np.random.default_rng(0)
    t1, t2 = rng.normal(size=(50, 3)) * 0.05, rng.normal(size=(50, 3)) * 0.05
    q1, q2 = rng.normal(size=(50, 4)), rng.normal(size=(50, 4))
    q1 /= np.linalg.norm(q1, axis=1, keepdims=True)
    q2 /= np.linalg.norm(q2, axis=1, keepdims=True)
    np.testing.assert_allclose(rho(t1, q1, t2, q2, OMEGA_PAPER), metrics_rho(t1, q1, t2, q2, omega=METRICS_OMEGA), atol=1e-12)
    # the radius query is exact against brute force, both quaternion signs included
    S = RhoSet(OMEGA_PAPER)
    S.add(t1, q1)
    i, j, d = S.neighbours(t2, -q2, 1.0)
    brute = metrics_rho(t2[:, None], q2[:, None], t1[None], q1[None], omega=METRICS_OMEGA)
    assert set(zip(i.tolist(), j.tolist())) == set(zip(*np.nonzero(brute <= 1.0)))
    np.testing.assert_allclose(d, brute[i, j], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"sims": 0}, "sims"),
        ({"sims": -5}, "sims"),
        ({"batch": 0}, "batch"),
        ({"held": 0}, "held"),
        ({"budget_s": 0.0}, "budget_s"),
        ({"budget_s": -1.0}, "budget_s"),
        ({"budget_s": float("nan")}, "budget_s"),
        ({"sims": 2.5}, "sims"),
    ],
)
def test_bad_budgets_are_typed_errors(box, panda, scattered, kwargs, field):
    s = AdaptiveSampler(box, panda, np.random.default_rng(0))
    with pytest.raises(SpecError, match=field):
        run_adaptive(s, scattered, _label, **{"sims": 10, "batch": 5, **kwargs})
    assert len(s.sims) == 0, "nothing was simulated"


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"explore": 1.5}, "explore"),
        ({"eps": 0.0}, "eps"),
        ({"step": -1.0}, "step"),
        ({"explorers": ["zhou2"]}, "explorers"),
        ({"explorers": []}, "explorers"),
        ({"repulsion": float("nan")}, "repulsion"),
    ],
)
def test_bad_parameters_are_typed_errors(box, panda, kwargs, field):
    with pytest.raises(SpecError, match=field):
        AdaptiveSampler(box, panda, np.random.default_rng(0), **kwargs)


def test_observe_checks_its_rows(box, panda):
    s = AdaptiveSampler(box, panda, np.random.default_rng(0))
    with pytest.raises(SpecError, match="labels"):
        s.observe(np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 1)), np.zeros(2, bool))


def test_an_object_without_feasible_grasps_fails_after_a_bounded_search(panda):
    import trimesh

    from graspgrid.filtering import make_filter
    from graspgrid.objects.mesh import load_object

    # a 14 cm ball: every antipodal chord (>= 12 cm) is wider than the Panda opens (8 cm), and the
    # explorers' first 300 candidates each hold no feasible pose
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.07)
    obj = load_object(trimesh.exchange.ply.export_ply(ball, encoding="binary"), file_type="ply", name="ball")
    s = AdaptiveSampler(obj, panda, np.random.default_rng(0))
    with pytest.raises(SpecError, match=r"no feasible grasp.*300 attempts"):
        run_adaptive(s, make_filter(obj, panda, poses="scattered"), _label, sims=10, batch=5, max_attempts=300)
    assert len(s.sims) == 0
