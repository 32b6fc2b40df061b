"""Stop signals as an exception, so that an interrupted run cleans up and exits ``128 + signum``.

:func:`stop_on_signals` turns SIGINT, SIGTERM and SIGHUP into :class:`~mirrorkit.core.errors.Interrupted`;
every ``finally`` on the way out runs (:class:`mirrorkit.io.outputs.Outputs` removes its temporary
files). :func:`held` delays them over a short critical section (putting a run's outputs in place), so
that the outputs appear together or not at all. Light: imports nothing heavy (the CLI uses it).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

from mirrorkit.core.errors import Interrupted

#: The signals :func:`stop_on_signals` turns into :class:`~mirrorkit.core.errors.Interrupted`.
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")

_holding = 0  # critical sections open
_pending: list[int] = []
_received: list[int] = []  # the stop signals that came within stop_on_signals


def _on_signal(signum: int, frame: object) -> None:
    _received.append(signum)
    if _holding:
        _pending.append(signum)
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`~mirrorkit.core.errors.Interrupted`.

    Signals that are ignored when the block starts (``nohup``) stay ignored. Outside the main
    thread this does nothing (Python runs signal handlers in the main thread only).

    An error that ends the block after a stop signal came is the signal's doing, whatever its type:
    raised inside a library, :class:`~mirrorkit.core.errors.Interrupted` can come out as that library's
    error (a Ctrl-C while numpy is imported is numpy's ImportError), or as a reader's message about
    a damaged file; so it is raised as :class:`~mirrorkit.core.errors.Interrupted` (exit 128 + signum).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[int, Any] = {}
    for name in STOP_SIGNALS:
        signum = getattr(signal, name, None)
        if signum is not None and signal.getsignal(signum) is not signal.SIG_IGN:
            previous[signum] = signal.signal(signum, _on_signal)
    _received.clear()
    try:
        yield
    except Exception as exc:  # re-raised: as the signal that caused it, if one came
        if _received:
            raise Interrupted(_received[0]) from exc
        raise
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)


@contextlib.contextmanager
def held() -> Iterator[None]:
    """A critical section: a stop signal that arrives inside it is raised when it ends (if it ends
    without an exception; otherwise that exception goes on)."""
    global _holding
    _holding += 1
    try:
        yield
    finally:
        _holding -= 1
    if not _holding and _pending:
        signum = _pending[0]
        _pending.clear()
        raise Interrupted(signum)
