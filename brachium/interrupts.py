"""Ctrl-C and SIGTERM for the commands: record the signal, stop, exit ``128 + signum``.

:func:`handling_interrupts` installs one handler for SIGINT and SIGTERM for the duration of a
command. The handler records the signal, then raises :class:`~brachium.errors.Interrupted` (a
``KeyboardInterrupt``) so that Python code stops at once. Native code is not always stopped by
an exception: CasADi's Ipopt interface checks for signals between iterations and may end the
solve with ``NonIpopt_Exception_Thrown`` or ``User_Requested_Stop`` and *return normally*, and
CVODES may turn it into a failed integration. The recorded signal (:func:`received`) is therefore
the truth: a run during which a signal arrived is interrupted, whatever the solver says.

Inside :func:`deferred` the first signal is only recorded (a computation that must not be cut,
such as one CasADi call whose result is worth keeping, runs to its end and the caller checks
:func:`received`); a second signal raises. Inside :func:`shielded` every signal is only recorded
(used while a run directory is being finalised).

Exit status: 130 for SIGINT and 143 for SIGTERM (the shell's ``128 + signum``).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

from brachium.errors import Interrupted

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _State:
    def __init__(self) -> None:
        self.received: list[int] = []
        self.deferred = 0
        self.shielded = 0
        self.once = False


_state = _State()


def _handler(signum: int, frame: FrameType | None) -> None:
    _state.received.append(signum)
    if _state.shielded or (_state.deferred and len(_state.received) == 1) or \
            (_state.once and len(_state.received) > 1):
        return
    raise Interrupted(signum)


def received() -> int | None:
    """The first signal received since :func:`handling_interrupts` began, or None."""
    return _state.received[0] if _state.received else None


def exit_code(signum: int) -> int:
    """``128 + signum``: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + int(signum)


@contextlib.contextmanager
def handling_interrupts(once: bool = False) -> Iterator[None]:
    """Install the recording handler for SIGINT and SIGTERM; restore the previous ones after.

    ``once``: only the first signal raises, later ones are only recorded (a pool's worker:
    a terminal's Ctrl-C and the parent's SIGTERM both arrive, and the second must not cut
    the finalising of what the first interrupted; the parent kills a worker that does not
    stop).

    A signal that is ignored when the command starts (``SIG_IGN``: SIGINT of a background job
    started by a non-interactive shell, ``nohup``) stays ignored, as Python itself does for
    SIGINT. Outside the main thread (where Python cannot set handlers) this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS
                if signal.getsignal(s) is not signal.SIG_IGN}
    outer_once = _state.once
    _state.received.clear()
    _state.deferred = _state.shielded = 0
    _state.once = once
    for s in previous:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        _state.once = outer_once
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Let the enclosed computation finish on the first signal (a second one raises)."""
    _state.deferred += 1
    try:
        yield
    finally:
        _state.deferred -= 1


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """Record every signal without raising while the enclosed block runs."""
    _state.shielded += 1
    try:
        yield
    finally:
        _state.shielded -= 1
