"""Batched grasp simulation with MuJoCo's multi-threaded rollout, and grasp labels.

:class:`GraspSimulator` holds one compiled :class:`~graspgrid.simulation.model.GraspModel`
per object and simulates any number of grasps (hand poses in the object frame) in
batches through :class:`~graspgrid.simulation.episode.EpisodeRunner` (``mujoco.rollout``,
phase by phase). Every grasp starts from a fully specified state (``mjSTATE_FULLPHYSICS``
plus a zero solver warm start) and each phase continues exactly from the previous one's
end, so its result depends only on its pose and the spec: bit-identical for any thread
count, any grouping of grasps into batches, and with or without early stopping.

Episodes and early stopping
---------------------------
A grasp's episode ends at the end of the first phase (close, linear shake; the last phase
ends every episode anyway) after which :func:`episode_decided` holds: its record so far is
unstable (:func:`check_trajectory` raises) or :func:`trajectory_labels` of its record so
far says the object is not in the gripper. A lost object is lost for good: there is no
gravity here, so shaking the hand further could at most bring a drifting object back
between the fingers by chance, which no real grasp would do. Every label is computed from
the record up to the episode's end, whether or not the grasp was simulated past it
(``early_stop=False`` simulates every phase of every grasp and cuts the record at the same
place; ``early_stop=True``, the default, stops simulating it), so the knob changes speed,
never results, and is not part of the spec.

Divergence
----------
:func:`check_trajectory` is the one choke point that decides whether a simulated grasp
is trustworthy. It raises :class:`~graspgrid.errors.SimulationDivergedError` on NaN /
infinite sensor values, a non-monotonic clock (a reset), an object more than 100 m from
the hand (MuJoCo's "huge value"), an object speed relative to the
hand above the spec's ``max_linear_speed`` / ``max_angular_speed``, or a MuJoCo warning
(arena full, bad positions or accelerations) raised while that grasp ran. Warnings are
collected with a MuJoCo warning handler and attributed to the grasp whose step raised
them (see :mod:`~graspgrid.simulation.episode`). MuJoCo's auto-reset is off in the model, so bad states also stay in the record as
NaN or huge values for the value checks. :meth:`GraspSimulator.simulate`
catches it per grasp and records ``sim_status = "unstable"`` (object_in_gripper False,
numbers null, the error message as its reason); one bad grasp never fails a chunk.

Labels (per grasp; ACRONYM's field names)
------------------------------------------
object_in_gripper : the object touches both fingers at the end of the episode; for a linkage hand
    (whose members other than the pads can touch it) it also keeps the pads apart: their opening
    at the end, from the pad geoms' positions, is above the fully closed one (:class:`~graspgrid.
    simulation.model.PadOpening`), so an object held behind pads that closed on each other is not in it.
object_motion_during_closing_linear / _angular : ∫|v| dt [m] and ∫|ω| dt [rad] of the
    object's centre of mass / orientation relative to the hand during closing,
    computed as sums of per-step displacements and rotation angles.
object_motion_during_shaking_linear / _angular : the same over the shaking steps of the
    episode (over the linear shake only when the object was lost there); null when the
    object was lost during closing (no shaking step in its episode).
final_opening : distance between the pads at the end of the closing phase [m] (prismatic fingers: from
    their joints; linkage fingers: from the pad geoms' positions) (the grasp width
    the gripper settled at; ACRONYM-style exports carry it).
sim_unstable_reason : why an unstable grasp is unstable (null when ok).
in_gripper_after_closing : (diagnostic, not written to chunk files) the object touched both
    fingers at the end of the closing phase; with object_in_gripper it tells grasps lost
    while closing from grasps lost while shaking.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from graspgrid.errors import SimulationDivergedError, SpecError
from graspgrid.grippers.description import GripperDescription
from graspgrid.objects.mesh import GraspObject
from graspgrid.simulation.episode import EpisodeRunner
from graspgrid.simulation.model import SENSOR_LAYOUT, GraspModel, PadOpening, build_model
from graspgrid.simulation.spec import SimulationSpec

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
    episode_steps: np.ndarray | None = None  # (N,) int, steps in each grasp's episode (diagnostic)

    def __len__(self) -> int:
        return len(self.status)

    @classmethod
    def empty(cls, n: int) -> SimulationResult:
        nan = np.full(n, np.nan)
        return cls(
            status=np.full(n, STATUS_OK, object),
            object_in_gripper=np.zeros(n, bool),
            closing_linear=nan.copy(),
            closing_angular=nan.copy(),
            shaking_linear=nan.copy(),
            shaking_angular=nan.copy(),
            final_opening=nan.copy(),
            in_gripper_after_closing=np.zeros(n, bool),
            episode_steps=np.zeros(n, np.int64),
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
            "sim_unstable_reason": [None if v else self.reasons.get(i) or "unstable" for i, v in enumerate(ok)],
        }


class GraspSimulator:
    """Simulates grasps of one object. Not thread-safe; one per worker.

    obj : the object. spec : the simulation spec. nthread : rollout threads (1 = run on
    the calling thread). batch_size : grasps per batch (memory ~ batch_size x steps x
    nsensor doubles). model : a prebuilt model (else built, decomposing the object).
    early_stop : stop simulating a grasp once its episode is decided (see the module
    docstring); results are identical either way. gripper : the description of ``spec.gripper``
    (default: resolved among the built-ins).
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
        early_stop: bool = True,
        gripper: GripperDescription | None = None,
    ):
        self.spec = spec or SimulationSpec()
        self.gm = model or build_model(obj, self.spec, cache_dir=cache_dir, gripper=gripper)
        if nthread < 1 or batch_size < 1:
            raise ValueError("nthread and batch_size must be >= 1")
        self.nthread = int(nthread)
        self.batch_size = int(batch_size)
        self.early_stop = bool(early_stop)
        self._episodes: EpisodeRunner | None = EpisodeRunner(self.gm.model, self.gm.controls, self.spec.phase_steps, self.nthread)

    def close(self) -> None:
        if self._episodes is not None:
            self._episodes.close()
            self._episodes = None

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

    def simulate(self, hand_poses: np.ndarray, progress=None) -> SimulationResult:
        """Simulate (N,4,4) hand poses in the object frame [m]; returns their labels.

        ``progress(done)``, if given, is called with the grasps simulated so far after each batch.
        """
        t0 = time.perf_counter()
        T = np.asarray(hand_poses, np.float64).reshape(-1, 4, 4)
        if not np.all(np.isfinite(T)):
            bad = int(np.argmax(~np.all(np.isfinite(T), axis=(1, 2))))
            raise SpecError(f"hand pose {bad} has NaN/inf entries")
        res = SimulationResult.empty(len(T))
        max_opening = self.gm.gripper.max_opening
        runner = self._episodes
        assert runner is not None, "GraspSimulator.simulate after close()"

        pads = self.gm.pad_opening

        def decided(record: np.ndarray, warning: str | None) -> bool:
            return episode_decided(record, self.spec, max_opening, warning, pads=pads)

        for a in range(0, len(T), self.batch_size):
            idx = np.arange(a, min(a + self.batch_size, len(T)))
            episodes = runner.run(self.gm.initial_states(T[idx]), decided, early_stop=self.early_stop)
            for i, ep in zip(idx, episodes):
                self._label(res, i, ep.record, ep.warning, ep.steps)
            if progress is not None:
                progress(int(idx[-1]) + 1)
        res.seconds = time.perf_counter() - t0
        return res

    # ----------------------------------------------------------------- private

    def _label(self, res: SimulationResult, i: int | np.integer, sens: np.ndarray, warning: str | None, steps: int) -> None:
        """Labels of grasp ``i`` from its episode's record ``sens`` (T_i, nsensor) of ``steps`` steps into ``res``."""
        # SimulationResult.empty, which made ``res``, fills both diagnostic arrays.
        assert res.episode_steps is not None and res.in_gripper_after_closing is not None
        res.episode_steps[i] = steps
        try:
            check_trajectory(sens, self.spec, warning)
        except SimulationDivergedError as e:
            res.status[i] = STATUS_UNSTABLE
            res.object_in_gripper[i] = False
            res.reasons[int(i)] = str(e)
            return
        lab = trajectory_labels(sens, self.spec, self.gm.gripper.max_opening, pads=self.gm.pad_opening)
        res.object_in_gripper[i] = lab["object_in_gripper"]
        res.closing_linear[i] = lab["closing_linear"]
        res.closing_angular[i] = lab["closing_angular"]
        shaken = steps > self.spec.phase_steps[0] or steps == self.spec.total_steps
        res.shaking_linear[i] = lab["shaking_linear"] if shaken else np.nan
        res.shaking_angular[i] = lab["shaking_angular"] if shaken else np.nan
        res.final_opening[i] = lab["final_opening"]
        res.in_gripper_after_closing[i] = lab["in_gripper_after_closing"]


def _step_motion(sens: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step displacement [m] and rotation angle [rad] of the object rel. to the hand, (T-1,)."""
    p = sens[:, slice(*SENSOR_LAYOUT["pos"])]
    q = sens[:, slice(*SENSOR_LAYOUT["quat"])]
    dp = np.sqrt(np.sum(np.diff(p, axis=0) ** 2, axis=1))
    dots = np.abs(np.sum(q[1:] * q[:-1], axis=1)) / np.maximum(np.linalg.norm(q[1:], axis=1) * np.linalg.norm(q[:-1], axis=1), 1e-300)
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
        raise SimulationDivergedError(f"runaway object speed {v[k]:.3g} m/s > {spec.max_linear_speed} m/s at t = {k * spec.timestep:.3f} s")
    if len(w) and w.max() > spec.max_angular_speed:
        k = int(np.argmax(w))
        raise SimulationDivergedError(
            f"runaway object spin {w[k]:.3g} rad/s > {spec.max_angular_speed} rad/s at t = {k * spec.timestep:.3f} s"
        )


def trajectory_labels(sens: np.ndarray, spec: SimulationSpec, max_opening: float, pads: PadOpening | None = None) -> dict:
    """Labels of one checked (T, nsensor) sensor record (see the module docstring).

    ``pads`` (linkage hands, :attr:`GraspModel.pad_opening`): the opening comes from the pads'
    positions, and the object is in the gripper only if it also keeps the pads apart.
    """
    n_close = spec.phase_steps[0]
    dp, dth = _step_motion(sens)
    last = sens[-1]
    closed = sens[max(n_close - 1, 0)]
    touch = last[slice(*SENSOR_LAYOUT["touch"])]
    touch_closed = closed[slice(*SENSOR_LAYOUT["touch"])]
    held, held_closed = bool(touch[0] > 0 and touch[1] > 0), bool(touch_closed[0] > 0 and touch_closed[1] > 0)
    if pads is None:
        q_closed = closed[slice(*SENSOR_LAYOUT["fingers"])]
        final_opening = float(max(0.0, max_opening - q_closed.sum()))
    else:
        final_opening = max(0.0, pads.opening(closed))
        held = held and pads.opening(last) > pads.closed
        held_closed = held_closed and final_opening > pads.closed
    return {
        "object_in_gripper": held,
        "in_gripper_after_closing": held_closed,
        "closing_linear": float(dp[:n_close].sum()),
        "closing_angular": float(dth[:n_close].sum()),
        "shaking_linear": float(dp[n_close:].sum()),
        "shaking_angular": float(dth[n_close:].sum()),
        "final_opening": final_opening,
    }


def episode_decided(
    sens: np.ndarray, spec: SimulationSpec, max_opening: float, warning: str | None = None, *, pads: PadOpening | None = None
) -> bool:
    """Whether a grasp's episode ends with the (T, nsensor) record so far (T = a phase end).

    True when the record is unstable (:func:`check_trajectory` raises) or
    :func:`trajectory_labels` of it says the object is not in the gripper: both stay so
    for the rest of the episode by definition (see the module docstring), so the labels
    are those of this record. ``trajectory_labels`` must therefore accept a record that
    ends at any phase end.
    """
    try:
        check_trajectory(sens, spec, warning)
    except SimulationDivergedError:
        return True
    return not trajectory_labels(sens, spec, max_opening, pads)["object_in_gripper"]


def simulate_grasps(
    obj: GraspObject,
    hand_poses: np.ndarray,
    spec: SimulationSpec | None = None,
    *,
    nthread: int = 1,
    batch_size: int = DEFAULT_BATCH,
    cache_dir=None,
    gripper: GripperDescription | None = None,
) -> SimulationResult:
    """One-shot convenience: build the model, simulate ``hand_poses`` (N,4,4), close."""
    with GraspSimulator(obj, spec, nthread=nthread, batch_size=batch_size, cache_dir=cache_dir, gripper=gripper) as sim:
        return sim.simulate(hand_poses)
