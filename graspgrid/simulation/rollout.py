"""Batched grasp simulation with MuJoCo's multi-threaded rollout, and grasp labels.

:class:`GraspSimulator` holds one compiled :class:`~graspgrid.simulation.model.GraspModel`
per object and simulates any number of grasps (hand poses in the object frame) in
batches through :class:`mujoco.rollout.Rollout`. Every grasp starts from a fully
specified state (``mjSTATE_FULLPHYSICS`` plus a zero solver warm start), so its result
depends only on its pose and the spec: bit-identical for any thread count and any
grouping of grasps into batches.

Divergence
----------
:func:`check_trajectory` is the one choke point that decides whether a simulated grasp
is trustworthy. It raises :class:`~graspgrid.errors.SimulationDivergedError` on NaN /
infinite sensor values, a non-monotonic clock (a reset), an object more than 100 m from
the hand (MuJoCo's "huge value"), an object speed relative to the
hand above the spec's ``max_linear_speed`` / ``max_angular_speed``, or a MuJoCo warning
(arena full, bad positions or accelerations) raised while that grasp ran. Warnings are
collected with a MuJoCo warning handler during each rollout call; when a batch raised any,
it is rerun grasp by grasp (same results: deterministic) so each warning lands on its own
grasp. MuJoCo's auto-reset is off in the model, so bad states also stay in the record as
NaN or huge values for the value checks. :meth:`GraspSimulator.simulate`
catches it per grasp and records ``sim_status = "unstable"`` (object_in_gripper False,
numbers null); one bad grasp never fails a chunk.

Labels (per grasp; ACRONYM's field names)
------------------------------------------
object_in_gripper : the object touches both fingers at the end of the episode.
object_motion_during_closing_linear / _angular : ∫|v| dt [m] and ∫|ω| dt [rad] of the
    object's centre of mass / orientation relative to the hand during closing,
    computed as sums of per-step displacements and rotation angles.
object_motion_during_shaking_linear / _angular : the same over both shakes.
final_opening : distance between the pads at the end [m].
in_gripper_after_closing : (diagnostic, not written to chunk files) the object touched both
    fingers at the end of the closing phase; with object_in_gripper it tells grasps lost
    while closing from grasps lost while shaking.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import mujoco.rollout
import numpy as np

from ..errors import SimulationDivergedError, SpecError
from ..objects import GraspObject
from .model import SENSOR_LAYOUT, GraspModel, build_model
from .spec import SimulationSpec

STATUS_OK, STATUS_UNSTABLE = "ok", "unstable"
DEFAULT_BATCH = 64
MAX_DISTANCE = 100.0  # m; farther from the hand is a huge (diverged) state, never physics


@dataclass
class SimulationResult:
    """Labels of N simulated grasps (arrays of length N; NaN where a grasp was unstable)."""

    status: np.ndarray  # (N,) object: "ok" / "unstable"
    object_in_gripper: np.ndarray  # (N,) bool
    closing_linear: np.ndarray  # (N,) float64 [m]
    closing_angular: np.ndarray  # (N,) float64 [rad]
    shaking_linear: np.ndarray  # (N,) float64 [m]
    shaking_angular: np.ndarray  # (N,) float64 [rad]
    final_opening: np.ndarray  # (N,) float64 [m]
    in_gripper_after_closing: np.ndarray | None = None  # (N,) bool, diagnostic (not a chunk column)
    reasons: dict[int, str] = field(default_factory=dict)  # grasp index -> why unstable
    seconds: float = 0.0

    def __len__(self) -> int:
        return len(self.status)

    @classmethod
    def empty(cls, n: int) -> "SimulationResult":
        nan = np.full(n, np.nan)
        return cls(
            np.full(n, STATUS_OK, object), np.zeros(n, bool), *(nan.copy() for _ in range(5)), np.zeros(n, bool)
        )

    @property
    def succeeded(self) -> int:
        return int(np.count_nonzero(self.object_in_gripper))

    @property
    def unstable(self) -> int:
        return int(np.count_nonzero(self.status == STATUS_UNSTABLE))

    def columns(self) -> dict[str, list]:
        """The chunk file's simulation columns (ACRONYM names), None where unknown."""

        def opt(a):
            return [None if not np.isfinite(v) else float(v) for v in a]

        ok = self.status == STATUS_OK
        return {
            "sim_status": [str(s) for s in self.status],
            "object_in_gripper": [bool(v) for v in self.object_in_gripper],
            "object_motion_during_closing_linear": opt(self.closing_linear),
            "object_motion_during_closing_angular": opt(self.closing_angular),
            "object_motion_during_shaking_linear": opt(self.shaking_linear),
            "object_motion_during_shaking_angular": opt(self.shaking_angular),
            "final_opening": opt(np.where(ok, self.final_opening, np.nan)),
        }


class GraspSimulator:
    """Simulates grasps of one object. Not thread-safe; one per worker.

    obj : the object. spec : the simulation spec. nthread : rollout threads (1 = run on
    the calling thread). batch_size : grasps per rollout call (memory ~ batch_size x
    steps x 35 doubles). model : a prebuilt model (else built, decomposing the object).
    """

    def __init__(
        self,
        obj: GraspObject,
        spec: SimulationSpec | None = None,
        *,
        nthread: int = 1,
        batch_size: int = DEFAULT_BATCH,
        cache_dir=None,
        model: GraspModel | None = None,
    ):
        self.spec = spec or SimulationSpec()
        self.gm = model or build_model(obj, self.spec, cache_dir=cache_dir)
        if nthread < 1 or batch_size < 1:
            raise ValueError("nthread and batch_size must be >= 1")
        self.nthread = int(nthread)
        self.batch_size = int(batch_size)
        m = self.gm.model
        self._datas = [mujoco.MjData(m) for _ in range(self.nthread)]
        self._pool = mujoco.rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self._control = self.gm.controls[None]  # (1, nstep, nu), tiled over the batch

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ public

    def simulate(self, hand_poses: np.ndarray) -> SimulationResult:
        """Simulate (N,4,4) hand poses in the object frame [m]; returns their labels."""
        t0 = time.perf_counter()
        T = np.asarray(hand_poses, np.float64).reshape(-1, 4, 4)
        if not np.all(np.isfinite(T)):
            bad = int(np.argmax(~np.all(np.isfinite(T), axis=(1, 2))))
            raise SpecError(f"hand pose {bad} has NaN/inf entries")
        res = SimulationResult.empty(len(T))
        for a in range(0, len(T), self.batch_size):
            idx = np.arange(a, min(a + self.batch_size, len(T)))
            sens, warned = self._rollout(self.gm.initial_states(T[idx]), self._datas, self._pool)
            if warned:  # attribute MuJoCo warnings to grasps: rerun them one at a time
                for i in idx:
                    s1, w1 = self._rollout(self.gm.initial_states(T[i : i + 1]), self._datas[:1], None)
                    self._label(res, i, s1[0], w1)
            else:
                for j, i in enumerate(idx):
                    self._label(res, i, sens[j], None)
        res.seconds = time.perf_counter() - t0
        return res

    # ----------------------------------------------------------------- private

    def _rollout(self, states: np.ndarray, datas, pool) -> tuple[np.ndarray, str | None]:
        """Roll out ``states``; returns (B, nstep, nsensor) sensor records and the MuJoCo warnings raised, if any.

        MuJoCo's rollout resets each thread's data per trajectory, so the data's warning
        counters only describe the last one; instead a warning handler collects every
        warning raised during the call (it also keeps MuJoCo from writing MUJOCO_LOG.TXT).
        The handler is process-wide while the call runs and is reset to MuJoCo's default after.
        """
        m = self.gm.model
        warm = np.zeros((len(states), m.nv))
        messages: list[str] = []
        mujoco.set_mju_user_warning(messages.append)
        try:
            if pool is None:
                _, sens = mujoco.rollout.rollout(m, datas[0], states, self._control, initial_warmstart=warm)
            else:
                _, sens = pool.rollout(m, datas, states, self._control, initial_warmstart=warm)
        finally:
            mujoco.set_mju_user_warning(None)
        return sens, ("; ".join(sorted(set(messages))) or None)

    def _label(self, res: SimulationResult, i: int, sens: np.ndarray, warning: str | None) -> None:
        try:
            check_trajectory(sens, self.spec, warning)
        except SimulationDivergedError as e:
            res.status[i] = STATUS_UNSTABLE
            res.object_in_gripper[i] = False
            res.reasons[int(i)] = str(e)
            return
        lab = trajectory_labels(sens, self.spec, self.gm.gripper.max_opening)
        res.object_in_gripper[i] = lab["object_in_gripper"]
        res.closing_linear[i] = lab["closing_linear"]
        res.closing_angular[i] = lab["closing_angular"]
        res.shaking_linear[i] = lab["shaking_linear"]
        res.shaking_angular[i] = lab["shaking_angular"]
        res.final_opening[i] = lab["final_opening"]
        res.in_gripper_after_closing[i] = lab["in_gripper_after_closing"]


def _step_motion(sens: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step displacement [m] and rotation angle [rad] of the object rel. to the hand, (T-1,)."""
    p = sens[:, slice(*SENSOR_LAYOUT["pos"])]
    q = sens[:, slice(*SENSOR_LAYOUT["quat"])]
    dp = np.sqrt(np.sum(np.diff(p, axis=0) ** 2, axis=1))
    dots = np.abs(np.sum(q[1:] * q[:-1], axis=1)) / np.maximum(
        np.linalg.norm(q[1:], axis=1) * np.linalg.norm(q[:-1], axis=1), 1e-300
    )
    dth = 2.0 * np.arccos(np.clip(dots, 0.0, 1.0))
    return dp, dth


def check_trajectory(sens: np.ndarray, spec: SimulationSpec, warning: str | None = None) -> None:
    """The divergence choke point: raise SimulationDivergedError if a grasp's (T, nsensor) record is untrustworthy."""
    if warning:
        raise SimulationDivergedError(f"MuJoCo warning during the rollout: {warning}")
    if not np.all(np.isfinite(sens)):
        k = int(np.argmax(~np.all(np.isfinite(sens), axis=1)))
        raise SimulationDivergedError(f"non-finite state at step {k} (t = {k * spec.timestep:.3f} s)")
    clock = sens[:, SENSOR_LAYOUT["clock"][0]]
    if len(clock) > 1 and not np.all(np.diff(clock) > 0):
        raise SimulationDivergedError("the simulation clock went backwards (the model was reset)")
    p = sens[:, slice(*SENSOR_LAYOUT["pos"])]
    if np.abs(p).max() > MAX_DISTANCE:
        raise SimulationDivergedError(f"object {np.abs(p).max():.3g} m from the hand (> {MAX_DISTANCE} m): huge state value")
    dp, dth = _step_motion(sens)
    v, w = dp / spec.timestep, dth / spec.timestep
    if len(v) and v.max() > spec.max_linear_speed:
        k = int(np.argmax(v))
        raise SimulationDivergedError(
            f"runaway object speed {v[k]:.3g} m/s > {spec.max_linear_speed} m/s at t = {k * spec.timestep:.3f} s"
        )
    if len(w) and w.max() > spec.max_angular_speed:
        k = int(np.argmax(w))
        raise SimulationDivergedError(
            f"runaway object spin {w[k]:.3g} rad/s > {spec.max_angular_speed} rad/s at t = {k * spec.timestep:.3f} s"
        )


def trajectory_labels(sens: np.ndarray, spec: SimulationSpec, max_opening: float) -> dict:
    """Labels of one checked (T, nsensor) sensor record (see the module docstring)."""
    n_close = spec.phase_steps[0]
    dp, dth = _step_motion(sens)
    last = sens[-1]
    q = last[slice(*SENSOR_LAYOUT["fingers"])]
    touch = last[slice(*SENSOR_LAYOUT["touch"])]
    touch_closed = sens[max(n_close - 1, 0), slice(*SENSOR_LAYOUT["touch"])]
    return {
        "object_in_gripper": bool(touch[0] > 0 and touch[1] > 0),
        "in_gripper_after_closing": bool(touch_closed[0] > 0 and touch_closed[1] > 0),
        "closing_linear": float(dp[:n_close].sum()),
        "closing_angular": float(dth[:n_close].sum()),
        "shaking_linear": float(dp[n_close:].sum()),
        "shaking_angular": float(dth[n_close:].sum()),
        "final_opening": float(max(0.0, max_opening - q.sum())),
    }


def simulate_grasps(
    obj: GraspObject,
    hand_poses: np.ndarray,
    spec: SimulationSpec | None = None,
    *,
    nthread: int = 1,
    batch_size: int = DEFAULT_BATCH,
    cache_dir=None,
) -> SimulationResult:
    """One-shot convenience: build the model, simulate ``hand_poses`` (N,4,4), close."""
    with GraspSimulator(obj, spec, nthread=nthread, batch_size=batch_size, cache_dir=cache_dir) as sim:
        return sim.simulate(hand_poses)
