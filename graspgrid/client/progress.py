"""What :meth:`Client.wait <graspgrid.client.Client.wait>` shows while it polls: a rich progress bar of the chunks on a
terminal when rich is installed, else a plain line on stderr whenever a count or the state changes."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from graspgrid.client.models import _Task


class WaitProgress:
    """A rich progress bar on a terminal when rich is installed; else a plain line on stderr whenever a count changes."""

    def __init__(self, label: str, enabled: bool):
        self.label, self.enabled, self.last = label, enabled, (-1, -1, "")
        self.bar: Any = None
        self.task: Any = None
        if enabled and sys.stderr.isatty():
            try:
                from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
            except ImportError:
                return
            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), transient=False)
            self.bar.start()
            self.task = self.bar.add_task(label, total=None)

    def update(self, t: _Task) -> None:
        if not self.enabled:
            return
        done, total = t.progress
        if self.bar is not None:
            self.bar.update(self.task, completed=done, total=total or None, description=f"{self.label} [{t.state}]")
        elif (done, total, t.state) != self.last:
            print(f"{self.label}: {t.state}, {done}/{total} chunks", file=sys.stderr, flush=True)
        self.last = (done, total, t.state)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
