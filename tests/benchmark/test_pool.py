"""The local process pool: shard tasks on worker processes, with the results of this process; workers die with it."""

import os
import signal
import subprocess
import sys
import time

import pytest

from drivers.simulated.tip import SimulatedTip
from nanofab_cli.benchmark.pool import LocalPool, StopOnSignal
from nanofab_cli.benchmark.shards import InProcess, ShardTask


def test_the_pool_computes_the_same_results_as_this_process():
    tasks = [ShardTask("both", (0, 2), 11, 4, (("bounded_target", True),), SimulatedTip(strength=2.5)),
             ShardTask("baseline", (1, 3, 5), 12, 3, (("bounded_target", False),), SimulatedTip(strength=1.5))]
    progress = []
    pooled = LocalPool(2, StopOnSignal()).run(tasks, lambda number, p: progress.append((number, p.variant)))
    here = InProcess().run(tasks, lambda number, p: None)
    for a, b in zip(pooled, here):
        assert a.variant == b.variant
        assert [(r.run, r.n, r.episode_lengths, r.ruptures, r.success_trajectory) for r in a.runs] == \
               [(r.run, r.n, r.episode_lengths, r.ruptures, r.success_trajectory) for r in b.runs]
        assert a.showcase == b.showcase
    assert {number for number, _ in progress} == {0, 1}  # progress came back through the queue, task by task
    assert (1, "baseline") in progress


# --- a worker dies with its parent: the kernel's parent-death signal (Linux), and the portable orphan check

_WORKER = """
import os, sys, time
from nanofab_cli.benchmark import pool
if {only_polling}:
    sys.platform = "not-linux"  # no prctl: the orphan check alone
else:
    pool.ORPHAN_CHECK_INTERVAL_S = 1000.0  # the kernel's signal alone
pool._die_with_parent(int(sys.argv[1]))
print(os.getpid(), flush=True)
time.sleep(60)
"""

_PARENT = """
import subprocess, sys, time
worker = subprocess.Popen([sys.executable, "-c", sys.argv[1], str(__import__("os").getpid())], stdout=sys.stdout)
time.sleep(60)
"""


def _gone(pid):
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")  # a zombie computes nothing; whoever adopted it reaps it when it likes


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; prctl is Linux's")
@pytest.mark.parametrize("only_polling", [False, True], ids=["parent-death-signal", "orphan-check"])
def test_a_worker_ends_within_a_second_or_two_of_its_parents_sigkill(only_polling):
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, _WORKER.format(only_polling=only_polling)],
                              stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        assert not _gone(worker)
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 2.0
        while not _gone(worker) and time.monotonic() < deadline:
            time.sleep(0.02)
        alive = not _gone(worker)
        if alive:
            os.kill(worker, signal.SIGKILL)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    assert not alive, "the worker outlived its parent"


def test_a_worker_whose_parent_is_already_gone_exits_at_once():
    code = subprocess.run([sys.executable, "-c", "from nanofab_cli.benchmark import pool; pool._die_with_parent(-1); "
                           "print('still here')"], capture_output=True, text=True, timeout=60)
    assert code.returncode == 1 and code.stdout == ""


def test_a_worker_starts_with_the_terminals_stop_signals_blocked_and_then_ignores_them():
    """A Ctrl-C while a worker still imports torch waits in it, and is discarded once it ignores them (no traceback)."""
    import multiprocessing

    from nanofab_cli.benchmark import pool as pool_module

    context = multiprocessing.get_context("spawn")
    with pool_module._terminal_signals_blocked():
        bare = context.Pool(1)
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []).isdisjoint({signal.SIGINT, signal.SIGHUP})  # here: restored
    try:
        blocked = bare.apply(signal.pthread_sigmask, (signal.SIG_BLOCK, []))
    finally:
        bare.terminate()
        bare.join()
    assert {signal.SIGINT, signal.SIGHUP, signal.SIGQUIT} <= set(blocked)
    with pool_module._terminal_signals_blocked():
        workers = context.Pool(1, initializer=pool_module._start_worker, initargs=(context.Queue(), os.getpid()))
    try:
        disposition = workers.apply(signal.getsignal, (signal.SIGINT,))
        blocked = workers.apply(signal.pthread_sigmask, (signal.SIG_BLOCK, []))
    finally:
        workers.terminate()
        workers.join()
    assert disposition == signal.SIG_IGN
    assert signal.SIGINT not in blocked
