"""The signals that end a process, and keeping them away from a return to the origin.

Every catchable way to stop a process (Ctrl-C's SIGINT, `kill`'s SIGTERM, a closed terminal's or a
dropped SSH connection's SIGHUP, Ctrl-\\'s SIGQUIT) must end with the offsets at zero. Two pieces:

- `stop_signals(on_signal)`: while it is active, each of them calls `on_signal(signum)` instead of
  killing the process, so the caller can finish the step in hand and stop safely;
- `deferred()`: while it is active, none of them is acted on; they wait, and arrive when it ends.
  The envelope's return to zero runs inside it, so that no signal handler can raise in the middle of
  the ramp and leave a channel half way.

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


class Stopped(BaseException):
    """A stop signal ended the work at a point where stopping is safe; `signum` says which.

    A BaseException, like KeyboardInterrupt, so that no `except Exception` on its way takes it for an
    instrument's error; and not a KeyboardInterrupt, which click's prompt would turn into an abort.
    """

    def __init__(self, signum: int):
        super().__init__(describe(signum))
        self.signum = signum


def describe(signum: int) -> str:
    """What a stop signal means, in words, e.g. 'terminated (SIGTERM)'."""
    name = signal.Signals(signum).name
    return _WHY.get(name, name)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def stop_signals(on_signal: Callable[[int], None]) -> Iterator[None]:
    """Route every stop signal to `on_signal(signum)` while the block runs; the previous handlers after it.

    A signal the process was started ignoring stays ignored: `nohup` asks for a run that outlives its
    terminal's SIGHUP, and a shell starts background commands with SIGINT ignored (CPython itself leaves
    an ignored SIGINT alone). Outside the main thread (where Python cannot install handlers) it does nothing.
    """
    if not _main_thread():
        yield
        return
    previous = {}
    try:
        for signum in STOP_SIGNALS:
            if signal.getsignal(signum) is signal.SIG_IGN:
                continue
            previous[signum] = signal.signal(signum, lambda number, frame: on_signal(number))
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold back every stop signal while the block runs; those that came arrive at its end, in order.

    Not with the thread's signal mask: the kernel gives a process's signal to any thread that does not
    block it (torch starts one on import), and Python then runs the handler in the main thread at once,
    inside the block; with no handler but the default, the process dies there. So for the block each
    stop signal's handler is one that only notes it; the previous handlers come back at the end and are
    given what was noted (a default handler: the signal is raised again, to do what it would have done).
    """
    if not _main_thread():  # Python runs signal handlers in the main thread only; nothing to hold back here
        yield
        return
    noted: list[int] = []
    previous = {}
    try:
        for signum in STOP_SIGNALS:
            handler = signal.getsignal(signum)
            if handler is signal.SIG_IGN or handler is None:  # ignored, or not Python's to replace
                continue
            previous[signum] = signal.signal(signum, lambda number, frame: noted.append(number))
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum in noted:
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            else:  # SIG_DFL
                signal.raise_signal(signum)
