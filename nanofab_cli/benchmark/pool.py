"""The local process pool: an executor of shard tasks on this machine's cores.

Each task (`shards.ShardTask`) is computed by `shards.run_shard` in a worker process. A worker leaves
the terminal's stop signals to its parent, dies with its parent however the parent ends (SIGKILL
included), and sends its progress through a queue. A stop signal in the parent while the tasks are
computed (`StopOnSignal`) terminates every worker at once and raises drivers.signals.Stopped.
"""

from __future__ import annotations

import contextlib
import os
import time
from typing import Callable, Iterator, Sequence

from drivers.signals import Stopped
from nanofab_cli.benchmark.runner import Progress, VariantResult
from nanofab_cli.benchmark.shards import ShardTask, run_shard

_UPDATES = None  # in a worker process: the queue its progress goes to

ORPHAN_CHECK_INTERVAL_S = 0.5
"""How often a worker looks whether its parent is still alive (where the kernel cannot tell it)."""
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
PROGRESS_INTERVAL_S = 0.2
"""How often the parent passes on the workers' progress while it waits for them."""


def _start_worker(updates, parent_pid: int) -> None:
    """A worker dies with its parent, leaves the terminal's stop signals to it, and reports to `updates`.

    Ctrl-C, a closed terminal's SIGHUP and Ctrl-\\'s SIGQUIT reach the whole process group; the parent
    handles them and stops the workers (with SIGTERM, which a worker therefore keeps).
    """
    import signal

    global _UPDATES
    ignored = _terminal_stop_signals()
    for signum in ignored:
        signal.signal(signum, signal.SIG_IGN)
    if ignored and hasattr(signal, "pthread_sigmask"):
        # The worker was started with them blocked (`_terminal_signals_blocked`): one that came while it was
        # importing its modules is pending, and is discarded now that it is ignored.
        signal.pthread_sigmask(signal.SIG_UNBLOCK, ignored)
    _die_with_parent(parent_pid)
    _UPDATES = updates


def _terminal_stop_signals() -> set[int]:
    """The stop signals a terminal sends to the whole process group: Ctrl-C, a closed terminal, Ctrl-\\."""
    import signal

    return {getattr(signal, name) for name in ("SIGINT", "SIGHUP", "SIGQUIT") if hasattr(signal, name)}


@contextlib.contextmanager
def _terminal_signals_blocked() -> Iterator[None]:
    """Start workers with the terminal's stop signals blocked: a blocked mask is inherited by a spawned process.

    A worker imports torch before its initializer can ignore them, which takes seconds on a busy machine;
    a Ctrl-C then would end it with a traceback on the terminal. Blocked, the signal waits in the worker
    until the initializer discards it, and in this process until the block ends, when its handler runs.
    """
    import signal
    from multiprocessing import resource_tracker

    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    # Starting multiprocessing's resource tracker unblocks SIGINT in this thread when it is done: started
    # inside the block (by the pool's first lock), it would undo it before the workers are spawned.
    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _terminal_stop_signals())
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _die_with_parent(parent_pid: int) -> None:
    """End this worker as soon as the process that started it is gone, however it went (SIGKILL included).

    On Linux the kernel sends SIGKILL when the parent dies (PR_SET_PDEATHSIG). Strictly, when the parent's
    *thread* that started the worker ends: the pool's first workers are started by the thread that
    creates the pool (here the one running the shards, which waits for all of them), replacements for a
    worker that died by its maintenance thread, which runs until the pool is closed with no task left or
    terminated; either way no worker is killed while it has work. Elsewhere, and should the parent die
    before the request takes effect, a daemon thread notices that the worker was orphaned (its parent pid
    changes when it is handed to init or a subreaper) and exits.
    """
    import ctypes
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(ctypes.c_int(_PR_SET_PDEATHSIG), ctypes.c_ulong(signal.SIGKILL), ctypes.c_ulong(0),
                       ctypes.c_ulong(0), ctypes.c_ulong(0))
        except (OSError, AttributeError):  # no prctl to call: the thread below still works
            pass
    if os.getppid() != parent_pid:  # the parent died before the kernel was asked to watch it
        os._exit(1)
    threading.Thread(target=_exit_when_orphaned, args=(parent_pid,), name="exit-when-orphaned", daemon=True).start()


def _exit_when_orphaned(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(ORPHAN_CHECK_INTERVAL_S)
    os._exit(1)  # no cleanup: nobody is left to take the results


def _task_in_worker(number: int, task: ShardTask) -> VariantResult:
    return run_shard(task, on_progress=lambda p: _UPDATES.put((number, p)))


class StopOnSignal:
    """The stop signals while the runs are computed: the first raises Stopped, unless held back for a moment.

    Those that follow, while the workers are being stopped, are only noted.
    """

    def __init__(self):
        self.received: list[int] = []
        self._holding = False
        self._raised = False

    def __call__(self, signum: int) -> None:
        self.received.append(signum)
        if not self._holding:
            self.raise_held()

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """A signal in the block is raised by `raise_held`, not where it arrives."""
        self._holding = True
        try:
            yield
        finally:
            self._holding = False

    def raise_held(self) -> None:
        if self.received and not self._raised:
            self._raised = True
            raise Stopped(self.received[0])


class LocalPool:
    """Shard tasks on `workers` processes of this machine; a stop signal (through `stop`) stops them all at once."""

    def __init__(self, workers: int, stop: StopOnSignal):
        self.workers, self.stop = workers, stop

    def run(self, tasks: Sequence[ShardTask], on_progress: Callable[[int, Progress], None]) -> list[VariantResult]:
        """Every task on the pool's workers, their progress passed on as it comes; the results in task order."""
        import multiprocessing
        import queue as queue_module

        context = multiprocessing.get_context("spawn")  # no fork of a process that may hold OpenMP threads
        updates = context.Queue()

        def report_progress() -> None:
            while True:
                try:
                    on_progress(*updates.get_nowait())
                except queue_module.Empty:
                    return

        with self.stop.held():  # a stop signal waits until the pool exists, so that the pool is stopped with it
            with _terminal_signals_blocked():
                pool = context.Pool(self.workers, initializer=_start_worker, initargs=(updates, os.getpid()))
        try:
            self.stop.raise_held()
            pending = [pool.apply_async(_task_in_worker, (number, task)) for number, task in enumerate(tasks)]
            while not all(result.ready() for result in pending):
                report_progress()
                time.sleep(PROGRESS_INTERVAL_S)
            report_progress()
            results = [result.get() for result in pending]
        except BaseException:
            pool.terminate()
            raise
        else:
            pool.close()
        finally:
            pool.join()
        return results
