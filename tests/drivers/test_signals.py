# A test that sends a stop signal in this process sets the stop signals to their defaults first (default_dispositions):
# a process started by nohup ignores SIGHUP, one started in the background by a shell ignores SIGINT. It sends
# the signal with signal.raise_signal, to the calling thread, whose handler runs before the call returns; a
# signal taken by another thread (os.kill lets the kernel pick any that does not block it) is tested on its own
# (_signal_to_another_thread, and in a subprocess).
import signal

import pytest

from drivers import signals
from drivers.safety import ChannelLimits, OffsetEnvelope


@pytest.fixture
def default_dispositions():
    """Every stop signal at its default, whatever this test process inherited (a background shell ignores SIGINT)."""
    before = {s: signal.signal(s, signal.SIG_DFL) for s in signals.STOP_SIGNALS}
    yield
    for signum, handler in before.items():
        signal.signal(signum, handler)


def test_every_catchable_stop_signal_is_routed_to_the_callback_and_the_old_handler_comes_back(default_dispositions):
    seen = []
    before = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    with signals.stop_signals(seen.append):
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
            signal.raise_signal(signum)
    assert seen == [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT]
    assert {s: signal.getsignal(s) for s in signals.STOP_SIGNALS} == before


def test_a_signal_the_process_ignores_stays_ignored(default_dispositions):
    """`nohup` ignores SIGHUP so that a run outlives its terminal; stop_signals must not undo that."""
    seen = []
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    with signals.stop_signals(seen.append):
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
        signal.raise_signal(signal.SIGHUP)
        signal.raise_signal(signal.SIGTERM)
    assert seen == [signal.SIGTERM]
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN


def test_a_signal_during_a_deferred_block_arrives_only_after_it(default_dispositions):
    seen = []
    with signals.stop_signals(lambda signum: seen.append(("handler", signum))):
        with signals.deferred():
            signal.raise_signal(signal.SIGTERM)
            seen.append(("inside", None))
        seen.append(("after", None))
    assert seen == [("inside", None), ("handler", signal.SIGTERM), ("after", None)]


def _signal_to_another_thread(signum):
    """Send `signum` to a thread that is not the main one (the kernel may pick any thread that does not block it)."""
    import threading
    import time

    ready, done = threading.Event(), threading.Event()
    helper = threading.Thread(target=lambda: (ready.set(), done.wait(5)), daemon=True)
    helper.start()
    ready.wait(5)
    signal.pthread_kill(helper.ident, signum)
    time.sleep(0.05)  # the main thread would run a Python handler here, at its next instruction
    done.set()
    helper.join()


def test_a_signal_taken_by_another_thread_during_a_deferred_block_still_waits_for_its_end(default_dispositions):
    seen = []
    with signals.stop_signals(lambda signum: seen.append(("handler", signum))):
        with signals.deferred():
            _signal_to_another_thread(signal.SIGTERM)
            seen.append(("inside", None))
        seen.append(("after", None))
    assert seen == [("inside", None), ("handler", signal.SIGTERM), ("after", None)]


def test_a_default_signal_during_a_deferred_block_ends_the_process_only_after_it():
    import subprocess
    import sys

    script = (
        "import signal, sys, tests.drivers.test_signals as t\n"
        "from drivers import signals\n"
        "signal.signal(signal.SIGTERM, signal.SIG_DFL)\n"
        "with signals.deferred():\n"
        "    t._signal_to_another_thread(signal.SIGTERM)\n"
        "    print('the block ran to its end', flush=True)\n"
        "print('not reached', flush=True)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert result.returncode == -signal.SIGTERM, result
    assert result.stdout == "the block ran to its end\n", result


class _Source:
    channels = ("x",)
    unit = "V"

    def __init__(self):
        self.level = 0.5
        self.writes = []

    def read_setpoint(self, channel):
        return self.level

    def write_setpoint(self, channel, volts):
        self.level = volts
        self.writes.append(volts)
        if len(self.writes) == 2:  # a stop signal in the middle of the ramp
            signal.raise_signal(signal.SIGTERM)

    def close(self):
        pass


def test_a_stop_signal_whose_handler_raises_cannot_cut_a_return_to_zero_short(default_dispositions):
    source = _Source()
    envelope = OffsetEnvelope(source, {"x": ChannelLimits(-1, 1, 0.1, 1e6)}, sleep=lambda s: None)

    class Stop(Exception):
        pass

    def raise_stop(signum):
        raise Stop

    try:
        with signals.stop_signals(raise_stop):
            envelope.return_to_zero()
    except Stop:
        pass
    else:
        raise AssertionError("the pending signal was never delivered")
    assert source.level == 0.0
    assert len(source.writes) == 5


def test_describe_names_the_signal():
    assert "SIGHUP" in signals.describe(signal.SIGHUP)
    assert "Ctrl-C" in signals.describe(signal.SIGINT)


def test_a_signal_whose_default_action_ends_the_process_waits_for_the_deferred_block(tmp_path):
    import subprocess
    import sys

    code = (
        "import os, signal, time, torch\n"  # torch: other OS threads, any of which may take the signal
        "from drivers import signals\n"
        "with signals.deferred():\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    time.sleep(0.2)\n"
        "    print('inside', flush=True)\n"
        "print('after', flush=True)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.split() == ["inside"]
    assert result.returncode == -signal.SIGTERM


def test_nested_deferred_blocks_deliver_once_at_the_outermost_end(default_dispositions):
    seen = []
    with signals.stop_signals(seen.append):
        with signals.deferred():
            with signals.deferred():
                signal.raise_signal(signal.SIGHUP)
            seen.append("inner ended")
        seen.append("outer ended")
    assert seen == ["inner ended", signal.SIGHUP, "outer ended"]
