"""Grasp episodes rolled out phase by phase, each continued exactly, with early stopping.

An episode (see :mod:`graspgrid.simulation.spec`) is a sequence of phases — close, linear
shake, angular shake — of ``spec.phase_steps`` steps each. :class:`EpisodeRunner` rolls a
batch of grasps out one phase (a *segment*) at a time with :mod:`mujoco.rollout` and, after
each phase but the last, asks a ``decided(record, warning)`` predicate whether a grasp's
labels are settled by its record so far. With ``early_stop`` the settled grasps are not
simulated further; without it every grasp runs every phase, and its record is still cut at
the same phase end. Either way a grasp's episode (its record) ends at the end of the first
phase after which it is decided, so both give identical records and labels.

Exact continuation
------------------
A phase starts from the full physics state (``mjSTATE_FULLPHYSICS``) at the end of the
previous one *and* the constraint solver's warm start (``qacc_warmstart``, the last step's
accelerations): the solver stops at a tolerance, so its result depends on its starting
point, and continuing from a zero warm start would change the trajectory in the last bits.
``mujoco.rollout`` returns neither at the end of a batch of trajectories, so each grasp's
segment is one single-trajectory rollout on a worker's own ``MjData``, which holds the
final state and warm start when the call returns. The concatenated segment records are
bitwise equal to one rollout of the whole episode (tested); the first episode starts from
a zero warm start. Workers are ``nthread`` Python threads (MuJoCo's rollout releases the
GIL), so results do not depend on the thread count or on which worker runs which grasp.

MuJoCo warnings
---------------
A warning handler is installed for the duration of each segment; a warning is raised on
the thread that steps the grasp, and each worker records which grasp it is stepping, so
every warning lands on its own grasp (and MuJoCo writes no MUJOCO_LOG.TXT). A grasp's
warning text is the sorted set of messages of the phases of its episode.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

from graspgrid.simulation.model import STATE_SPEC

CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL.value


@dataclass
class Episode:
    """One grasp's episode: its sensor record, its MuJoCo warnings, the steps simulated in it.

    Sensor row k is the state at time k * dt (before step k). An episode that runs to the
    end has ``nstep`` rows (rows 0 .. nstep - 1, as one rollout records them); one that
    ends early at a phase end b has b + 1 rows: the last is the state at the phase's end,
    the row the next phase would begin with (so per-phase sums over steps are complete).
    """

    record: np.ndarray  # (nstep or steps + 1, nsensor)
    warning: str | None
    steps: int


class EpisodeRunner:
    """Rolls out batches of grasp episodes in phase segments on ``nthread`` workers. Not thread-safe.

    model : the MjModel. controls : (nstep, nu) open-loop controls of the whole episode.
    phase_steps : steps of each phase (zero-length phases are skipped); they sum to nstep.
    """

    def __init__(self, model: mujoco.MjModel, controls: np.ndarray, phase_steps, nthread: int = 1):
        self.model = model
        ends = np.cumsum([int(n) for n in phase_steps if int(n) > 0])
        self.segments = list(zip([0, *ends[:-1].tolist()], ends.tolist()))
        self.nstep = int(ends[-1]) if len(ends) else 0
        if controls.shape[0] != self.nstep:
            raise ValueError(f"{controls.shape[0]} control rows for an episode of {self.nstep} steps")
        self._controls = [np.ascontiguousarray(controls[None, a:b], np.float64) for a, b in self.segments]
        self.nthread = int(nthread)
        self.nstate = mujoco.mj_stateSize(model, STATE_SPEC)
        self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
        self._rollouts = [mujoco.rollout.Rollout(nthread=0) for _ in range(self.nthread)]
        self._executor = ThreadPoolExecutor(self.nthread, "graspgrid-rollout") if self.nthread > 1 else None
        self._sinks: dict[int, set] = {}  # thread ident -> warning messages of the grasp it steps

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None
        for r in self._rollouts:
            r.close()
        self._rollouts = []

    def run(
        self,
        states: np.ndarray,
        decided: Callable[[np.ndarray, str | None], bool],
        *,
        early_stop: bool = True,
    ) -> list[Episode]:
        """Episodes of (B, nstate) initial full physics states; ``decided(record, warning)`` ends one early."""
        m = self.model
        B = len(states)
        rec = np.empty((B, self.nstep + 1, m.nsensordata))  # + the end-of-phase row of the last phase
        state = np.array(states, np.float64, copy=True).reshape(B, self.nstate)
        warm = np.zeros((B, m.nv))
        messages: list[list[set[str]]] = [[set() for _ in self.segments] for _ in range(B)]  # grasp -> phase -> warnings
        n_phases = np.full(B, len(self.segments))  # phases in each grasp's episode
        open_ = np.ones(B, bool)
        for s, (_a, b) in enumerate(self.segments):
            run = np.flatnonzero(open_) if early_stop else np.arange(B)
            self._segment(run, s, state, warm, rec, messages)
            if s == len(self.segments) - 1:
                break
            for g in np.flatnonzero(open_):
                if decided(rec[g, : b + 1], _warning_text(messages[g][: s + 1])):
                    open_[g], n_phases[g] = False, s + 1
        out = []
        for i, k in enumerate(n_phases.tolist()):
            steps = self.segments[k - 1][1] if k else 0
            rows = self.nstep if k == len(self.segments) else steps + 1
            out.append(Episode(rec[i, :rows].copy(), _warning_text(messages[i][:k]), steps))
        return out

    # ----------------------------------------------------------------- private

    def _segment(self, run: np.ndarray, s: int, state, warm, rec, messages) -> None:
        """Roll grasps ``run`` through segment ``s``: records into ``rec``, end state and warm start in place.

        Row b (the phase's end, b = the segment's last step + 1) is also filled, except after
        the last phase: ``mj_forward`` at the end state with the next phase's first control
        computes what that phase's first step records there (bitwise; tested).
        """
        if not len(run):
            return
        sinks = self._sinks

        def on_warning(msg: str) -> None:
            sink = sinks.get(threading.get_ident())
            if sink is not None:
                sink.add(msg)

        mujoco.set_mju_user_warning(on_warning)
        try:
            if self._executor is None:
                self._work(0, iter(run.tolist()), None, s, state, warm, rec, messages)
            else:
                todo, lock = iter(run.tolist()), threading.Lock()
                futures = [self._executor.submit(self._work, k, todo, lock, s, state, warm, rec, messages) for k in range(self.nthread)]
                for f in futures:
                    f.result()
        finally:
            mujoco.set_mju_user_warning(None)

    def _work(self, k: int, todo, lock, s: int, state, warm, rec, messages) -> None:
        """Worker ``k``: take grasps from ``todo`` until none is left, each on this worker's MjData."""
        m, d, roll = self.model, self._datas[k], self._rollouts[k]
        a, b = self.segments[s]
        control = self._controls[s]
        next_control = self._controls[s + 1][0, 0] if s + 1 < len(self.segments) else None
        sens = np.empty((1, b - a, m.nsensordata))
        states_out = np.empty((1, b - a, self.nstate))
        me = threading.get_ident()
        try:
            while True:
                if lock is None:
                    i = next(todo, None)
                else:
                    with lock:
                        i = next(todo, None)
                if i is None:
                    return
                self._sinks[me] = messages[i][s]
                roll.rollout(
                    [m],
                    [d],
                    state[i : i + 1],
                    control,
                    control_spec=CONTROL_SPEC,
                    skip_checks=True,
                    nstep=b - a,
                    initial_warmstart=warm[i : i + 1],
                    state=states_out,  # preallocated: the wrapper would allocate one per call
                    sensordata=sens,
                )
                rec[i, a:b] = sens[0]
                # the data holds this single trajectory's end: the next phase continues from it exactly
                mujoco.mj_getState(m, d, state[i], STATE_SPEC)
                warm[i] = d.qacc_warmstart
                if next_control is not None:
                    d.ctrl[:] = next_control
                    mujoco.mj_forward(m, d)
                    rec[i, b] = d.sensordata
        finally:
            self._sinks.pop(me, None)


def _warning_text(phases: list[set]) -> str | None:
    msgs = set().union(*phases) if phases else set()
    return "; ".join(sorted(msgs)) or None
