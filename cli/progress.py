"""Progress of the long CLI commands on stderr: a rich bar on a terminal, plain lines otherwise.

One :class:`CommandProgress` per command (``graspgrid run``, ``evaluate``, ``simulate``,
``sample``, ``filter``, ``export``):

* stderr a terminal: a rich progress bar with done/total, rate [units/s] and ETA;
* stderr not a terminal (a log file, CI): one plain line per ~5 % of the total, and the
  last one, e.g. ``filter: 12/40 chunks (30 %), 3.1 chunks/s, ETA 9 s``;
* ``-q/--quiet`` (:func:`add_quiet_arg`, accepted by every subcommand): nothing; stdout keeps only the
  command's JSON summary.

The rate and ETA count from the start of the command (``initial``: units a resumed job had
done already, so they do not make it look faster).
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeRemainingColumn
from rich.text import Text

PLAIN_STEP = 0.05  # share of the total between two plain progress lines


QUIET_HELP = "no progress or messages on stderr (only the JSON summary); warnings and errors still print"
QUIET_NOOP_HELP = "accepted by every command; this one writes no progress or messages to stderr, so it changes nothing"


def add_quiet_arg(p, help: str = QUIET_HELP) -> None:
    """``-q`` / ``--quiet``, accepted by every subcommand: no progress and no messages on stderr, only the
    JSON summary on stdout (warnings and errors still print). Where a command has nothing to silence it
    is a no-op (``help=QUIET_NOOP_HELP``)."""
    p.add_argument("-q", "--quiet", action="store_true", help=help)


def stderr_console(quiet: bool = False) -> Console:
    """The console of a command's messages: stderr, silent under ``--quiet``."""
    return Console(stderr=True, quiet=quiet)


class _RateColumn(ProgressColumn):
    def __init__(self, unit: str) -> None:
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:
        return Text("" if task.speed is None else f"{task.speed:.3g} {self.unit}/s", style="progress.data.speed")


class CommandProgress:
    """Progress of ``total`` units (chunks, grasps, samples) of one command; a context manager.

    label : the command's name, first on each line.  unit : what is counted ('chunks').
    quiet : report nothing.  stream : where to report (default stderr); a terminal gets
    the rich bar, anything else plain lines.  :meth:`update` sets the units done,
    :meth:`advance` adds to them; ``note`` is appended to plain lines (e.g. poses done).
    """

    def __init__(
        self, label: str, total: int, *, unit: str = "chunks", quiet: bool = False, stream: TextIO | None = None, initial: int = 0
    ):
        self.label, self.unit, self.quiet = label, unit, quiet
        self.total = max(0, int(total))
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = int(initial)  # units already done when the command started (a resumed job)
        self._start = (time.perf_counter(), self.done)  # the rate counts from here
        self._last_step = -1  # plain mode: the last step of PLAIN_STEP reported
        self._finished = False
        self._bar: Progress | None = None
        self._task = None

    def __enter__(self) -> CommandProgress:
        if not self.quiet and self.tty:
            self._bar = Progress(
                TextColumn(f"{self.label}: {self.unit}"),
                BarColumn(),
                MofNCompleteColumn(),
                _RateColumn(self.unit),
                TimeRemainingColumn(),
                console=Console(file=self.stream),
            )
            self._bar.__enter__()
            self._task = self._bar.add_task(self.unit, total=self.total)
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)
            self._bar = None

    def advance(self, n: int = 1, note: str = "") -> None:
        self.update(self.done + n, note=note)

    def update(self, done: int, note: str = "", total: int | None = None) -> None:
        if total is not None:
            self.total = max(0, int(total))
        now, self.done = time.perf_counter(), int(done)
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done, total=self.total)
            return
        if self.done >= self.total:
            if self._finished:
                return  # the last line is out already
            self._finished = True
        else:
            step = math.floor(self.done / self.total / PLAIN_STEP + 1e-9)
            if step <= self._last_step:
                return
            self._last_step = step
        self.stream.write(self.line(now, note) + "\n")
        self.stream.flush()

    def line(self, now: float, note: str = "") -> str:
        """'filter: 12/40 chunks (30 %), 3.1 chunks/s, ETA 9 s[, note]'."""
        t0, d0 = self._start
        pct = 100.0 * self.done / self.total if self.total else 100.0
        text = f"{self.label}: {self.done:,}/{self.total:,} {self.unit} ({pct:.0f} %)"
        elapsed, gained = now - t0, self.done - d0
        if elapsed > 0 and gained > 0:
            rate = gained / elapsed
            text += f", {rate:.3g} {self.unit}/s"
            if self.done < self.total:
                text += f", ETA {_duration((self.total - self.done) / rate)}"
        return text + (f", {note}" if note else "")


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s} s" if s < 60 else f"{s // 60} min {s % 60:02d} s" if s < 3600 else f"{s // 3600} h {s % 3600 // 60:02d} min"
