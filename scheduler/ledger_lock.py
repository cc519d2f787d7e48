"""The ledger's owner lock: one dispatcher (controller, ``graspgrid run`` / ``evaluate``) per ledger file."""

from __future__ import annotations

import errno
import fcntl
import os

from graspgrid.errors import LedgerLockedError


class LedgerLock:
    """An exclusive, non-blocking ``flock`` on ``<ledger>.lock``; the file holds the owner's pid.

    The lock belongs to the open file description, so the kernel releases it when the
    owning process exits or is killed; the file itself is left in place (removing it
    would let two processes lock two different files of the same name).
    """

    def __init__(self, ledger_path: str):
        self.path = f"{ledger_path}.lock"
        self._fd: int | None = None

    def acquire(self) -> LedgerLock:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            holder = _read_pid(fd)
            os.close(fd)
            if e.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise
            raise LedgerLockedError(
                f"the ledger {self.path[:-5]} is owned by another controller or dispatcher "
                f"(pid {holder if holder is not None else 'unknown'}, lock {self.path}): one dispatcher per "
                "ledger; stop that process, or point this one at another ledger"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def _read_pid(fd: int) -> int | None:
    try:
        return int(os.pread(fd, 32, 0).decode().strip())
    except (OSError, ValueError):
        return None
