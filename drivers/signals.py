"""The signals that end a process, and keeping them away from a return to the origin.

Every catchable way to stop a process (Ctrl-C's SIGINT, `kill`'s SIGTERM, a closed terminal's or a
dropped SSH connection's SIGHUP, Ctrl-\\'s SIGQUIT) must end with the offsets at zero. Two pieces:

- `stop_signals(on_signal)`: while it is active, each of them calls `on_signal(signum)` instead of
  killing the process, so the caller can finish the step in hand and stop safely;
- `deferred()`: while it is active, none of them reaches its handler or its default action; they wait,
  and arrive when it ends. The envelope's return to zero runs inside it, so that no signal handler can
  raise in the middle of the ramp and no default action can end the process with a channel half way.

SIGKILL cannot be caught; the profile store is built so that it loses at most the episode in progress.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Callable, Iterator

STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT") if hasattr(signal, name)
)

_WHY = {"SIGINT": "interrupted (Ctrl-C)", "SIGTERM": "terminated (SIGTERM)",
        "SIGHUP": "the terminal or connection was closed (SIGHUP)", "SIGQUIT": "quit (SIGQUIT)"}


def describe(signum: int) -> str:
    """What a stop signal means, in words, e.g. 'terminated (SIGTERM)'."""
    name = signal.Signals(signum).name
    return _WHY.get(name, name)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def stop_signals(on_signal: Callable[[int], None]) -> Iterator[None]:
    """Route every stop signal to `on_signal(signum)` while the block runs; the previous handlers after it.

    Outside the main thread (where Python cannot install handlers) it does nothing.
    """
    if not _main_thread():
        yield
        return
    previous = {}
    try:
        for signum in STOP_SIGNALS:
            previous[signum] = signal.signal(signum, lambda number, frame: on_signal(number))
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


_deferring = 0  # depth of nested `deferred()` blocks
_pending: list[int] = []


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold back every stop signal while the block runs; those that came arrive, in order, at its end.

    A process-directed signal may be taken by any thread (torch and pyvisa start their own), so blocking
    it in one thread's mask does not hold it back. Instead the block swaps in handlers that only note the
    signal; at its end the previous handlers come back and each noted signal is delivered to them
    (a Python handler is called, a default action is raised again). Handlers run in the main thread
    only, so elsewhere there is nothing to hold back.
    """
    global _deferring
    if not _main_thread():
        yield
        return
    if _deferring:
        _deferring += 1
        try:
            yield
        finally:
            _deferring -= 1
        return
    previous = {}
    _deferring = 1
    try:
        for signum in STOP_SIGNALS:
            handler = signal.getsignal(signum)
            if handler is signal.SIG_IGN or handler is None:
                continue
            previous[signum] = signal.signal(signum, lambda number, frame: _pending.append(number))
        yield
    finally:
        _deferring = 0
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        arrived, _pending[:] = list(_pending), []
        for signum in arrived:
            _deliver(signum, previous.get(signum))


def _deliver(signum: int, handler) -> None:
    if callable(handler):
        handler(signum, None)
    elif handler == signal.SIG_DFL:
        signal.raise_signal(signum)
