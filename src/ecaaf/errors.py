"""How a run stops early: exceptions that mean "bad input" (the CLI turns each into one line and
exit code 2) and the stop signals (SIGINT, SIGTERM: one line, exit code 128 + the signal).

Stop signals. Inside :func:`stop_signals` (the ``ecaaf`` command installs it) SIGINT and SIGTERM
raise :class:`Interrupted`. Native code may swallow that exception: CasADi's IPOPT interface
catches it during a solve, reports the solve as failed and carries on, so a mission would go on
flying with changed results. Two guards: a stop signal that is not acknowledged (by
:func:`acknowledge_stop`, called wherever the exception is caught and handled) within
:data:`RESIGNAL_S` is signalled again, and that repeat raises it at the next line of Python code
run (a trace function: native code cannot catch it there); and :func:`stop_signals_received`
counts the signals so that code that finished a unit of work can tell that the unit was
interrupted (a campaign then saves no record of it).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any


class EcaafError(Exception):
    """Base of all user-facing errors; the message is one readable line."""


class ConfigError(EcaafError, ValueError):
    """A scenario or config file that fails validation."""


class InputError(EcaafError, ValueError):
    """Bad data given to an API or the CLI (a position outside the map, a malformed file...)."""


class Interrupted(BaseException):
    """A stop signal (SIGINT or SIGTERM) ended the run. A ``BaseException``, like
    ``KeyboardInterrupt``, so that no ``except Exception`` takes it for a failed test."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}")

    def __reduce__(self) -> tuple[type[Interrupted], tuple[int]]:
        return (Interrupted, (self.signum,))

    @property
    def exit_code(self) -> int:
        """The shell's convention for a process ended by a signal: 128 + its number."""
        return 128 + self.signum


def check_numbers(
    owner: str, obj: object, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()
) -> None:
    """Raise :class:`InputError` naming ``owner.attribute`` and its range unless each named
    attribute of ``obj`` is a finite number, > 0 (``positive``) or >= 0 (``non_negative``)."""
    for name in (*positive, *non_negative):
        v = getattr(obj, name)
        strict = name in positive
        number = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        if not (number and (v > 0 if strict else v >= 0)):
            raise InputError(
                f"{owner}.{name} must be a finite number {'> 0' if strict else '>= 0'}, got {v!r}"
            )


# --------------------------------------------------------------------------------------------
# Stop signals

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)
#: Seconds a raised stop may go unacknowledged before it is raised again (swallowed by native code).
RESIGNAL_S = 0.5


class _StopState:
    def __init__(self) -> None:
        self.lock = threading.RLock()  # re-entrant: a handler may run while the main thread holds it
        self.received = 0
        self.last_signum = int(signal.SIGINT)
        self.pending = False
        self.closing = False
        self.deferring = False
        self.repeater: threading.Thread | None = None
        self.tracing = False  # the next-line trace function is armed
        self.saved_trace: Any = None  # the trace function it replaced


_STATE = _StopState()


def stop_signals_received() -> int:
    """How many stop signals this process has received inside :func:`stop_signals` so far."""
    return _STATE.received


def raise_if_stopped_since(count: int) -> None:
    """Raise :class:`Interrupted` if a stop signal arrived since :func:`stop_signals_received`
    returned ``count`` (the work done since then was interrupted, whatever it returned)."""
    if _STATE.received != count:
        acknowledge_stop()
        raise Interrupted(_STATE.last_signum)


def acknowledge_stop() -> None:
    """The raised stop reached code that handles it: stop raising it again."""
    with _STATE.lock:
        _STATE.pending = False


def _repeat_unacknowledged() -> None:
    while True:
        time.sleep(RESIGNAL_S)
        with _STATE.lock:
            if not _STATE.pending or _STATE.closing:
                _STATE.repeater = None
                return
            os.kill(os.getpid(), _STATE.last_signum)


def _raise_at_next_line(frame: FrameType, event: str, arg: object) -> Any:
    """Trace function armed by a repeated stop: raises it at the next line of Python code run,
    which native code cannot swallow, unless the stop was acknowledged meanwhile."""
    with _STATE.lock:
        live = _STATE.pending and not (_STATE.deferring or _STATE.closing)
        signum = _STATE.last_signum
    if not live or event in ("call", "line"):
        with _STATE.lock:
            if _STATE.tracing:
                _STATE.tracing = False
                sys.settrace(_STATE.saved_trace)
        if live:
            raise Interrupted(signum)
        return None
    return _raise_at_next_line


def _arm_next_line(frame: FrameType | None) -> None:
    with _STATE.lock:
        if not _STATE.tracing:
            _STATE.saved_trace = sys.gettrace()
            _STATE.tracing = True
    f = frame
    while f is not None:
        f.f_trace = _raise_at_next_line
        f.f_trace_lines = True
        f = f.f_back
    sys.settrace(_raise_at_next_line)


def _on_stop_signal(signum: int, frame: FrameType | None) -> None:
    with _STATE.lock:
        if _STATE.closing:
            return
        _STATE.received += 1
        _STATE.last_signum = int(signum)
        if _STATE.deferring:  # cleanup under way: it re-raises the stop that started it
            return
        repeated = _STATE.pending
        _STATE.pending = True
        if _STATE.repeater is None:
            _STATE.repeater = threading.Thread(target=_repeat_unacknowledged, name="ecaaf-stop", daemon=True)
            _STATE.repeater.start()
    if repeated:
        # The stop raised before was not acknowledged: native code (a solver polling for
        # signals) swallowed it, and would swallow this one too. Raise it at the next line of
        # Python instead, once that code has returned.
        _arm_next_line(frame)
        return
    raise Interrupted(signum)


@contextmanager
def stops_deferred() -> Iterator[None]:
    """Inside this block a stop signal is counted but raises nothing: for cleanup (terminating
    worker processes) that a Ctrl-C must not cut short. One that arrived meanwhile is raised at
    the end of the block, unless the block runs while an exception is being handled (that
    exception goes on)."""
    with _STATE.lock:
        before, _STATE.deferring = _STATE.deferring, True
        count = _STATE.received
    try:
        yield
    finally:
        with _STATE.lock:
            _STATE.deferring = before
        if not before and _STATE.received != count and sys.exc_info()[0] is None:
            raise Interrupted(_STATE.last_signum)


@contextmanager
def stop_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` inside this block (main thread only; a
    no-op elsewhere); the previous handlers come back on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    with _STATE.lock:
        _STATE.closing = False
    for s in STOP_SIGNALS:
        signal.signal(s, _on_stop_signal)
    try:
        yield
    finally:
        with _STATE.lock:
            _STATE.closing, _STATE.pending = True, False
        for _ in range(100):  # bytecodes: a repeat already sent is handled (ignored) here
            pass
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
