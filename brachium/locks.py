"""One owner at a time for a run directory: an advisory lock beside it.

:func:`acquire` takes ``.<name>.lock`` in the directory's parent (beside the target, so that a
run which replaces the target as a whole keeps it) with ``flock(LOCK_EX | LOCK_NB)`` and writes
the holder into it: host, pid, command and start time. A second process that asks for the same
directory is refused with :class:`~brachium.errors.OutputDirectoryError` naming the holder.
The kernel drops a ``flock`` when its process ends, however it ends (SIGKILL, a crash), so the
lock of a dead process is simply taken over; its file, left behind, is rewritten.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import os
import socket
from dataclasses import dataclass
from pathlib import Path

from brachium.errors import OutputDirectoryError


@dataclass
class Lock:
    """A held lock: its file and open descriptor (released by :meth:`release`)."""

    path: Path
    fd: int

    def release(self) -> None:
        """Remove the lock file and drop the lock (idempotent)."""
        if self.fd < 0:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.close(self.fd)
        self.fd = -1


def lock_path(target: str | Path) -> Path:
    """The lock file of run directory ``target``: ``.<name>.lock`` beside it."""
    target = Path(target)
    return target.parent / f".{target.name}.lock"


def holder(target: str | Path) -> str | None:
    """What the lock file of ``target`` says of its holder, or None without one."""
    try:
        return lock_path(target).read_text().strip() or None
    except OSError:
        return None


def acquire(target: str | Path, *, command: str, option: str = "--out") -> Lock:
    """Take the lock of run directory ``target`` (its parent must exist).

    Raises:
        OutputDirectoryError: another live process holds it; the message names the holder
            (host, pid, command, start time) and ``option``.
    """
    path = lock_path(target)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        who = holder(target) or "another process"
        raise OutputDirectoryError(
            f"{option} {target}: in use by {who}; wait for it to finish or choose another "
            f"directory") from None
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    text = f"{command} (pid {os.getpid()} on {socket.gethostname()}, since {started})\n"
    os.ftruncate(fd, 0)
    os.pwrite(fd, text.encode(), 0)
    return Lock(path, fd)


__all__ = ["Lock", "acquire", "holder", "lock_path"]
