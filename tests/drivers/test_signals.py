import os
import signal

from drivers import signals
from drivers.safety import ChannelLimits, OffsetEnvelope


def test_every_catchable_stop_signal_is_routed_to_the_callback_and_the_old_handler_comes_back():
    seen = []
    before = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    with signals.stop_signals(seen.append):
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
            os.kill(os.getpid(), signum)
    assert seen == [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT]
    assert {s: signal.getsignal(s) for s in signals.STOP_SIGNALS} == before


def test_a_signal_during_a_deferred_block_arrives_only_after_it():
    seen = []
    with signals.stop_signals(lambda signum: seen.append(("handler", signum))):
        with signals.deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            seen.append(("inside", None))
        seen.append(("after", None))
    assert seen == [("inside", None), ("handler", signal.SIGTERM), ("after", None)]


class _Source:
    channels = ("x",)

    def __init__(self):
        self.level = 0.5
        self.writes = []

    def read_voltage(self, channel):
        return self.level

    def write_voltage(self, channel, volts):
        self.level = volts
        self.writes.append(volts)
        if len(self.writes) == 2:  # a stop signal in the middle of the ramp
            os.kill(os.getpid(), signal.SIGTERM)

    def close(self):
        pass


def test_a_stop_signal_whose_handler_raises_cannot_cut_a_return_to_zero_short():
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


def test_nested_deferred_blocks_deliver_once_at_the_outermost_end():
    seen = []
    with signals.stop_signals(seen.append):
        with signals.deferred():
            with signals.deferred():
                os.kill(os.getpid(), signal.SIGHUP)
            seen.append("inner ended")
        seen.append("outer ended")
    assert seen == ["inner ended", signal.SIGHUP, "outer ended"]
