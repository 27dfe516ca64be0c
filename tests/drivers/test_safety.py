import pytest

from drivers.errors import InstrumentError, LimitError
from drivers.safety import Axis, ChannelLimits, LeftBehindError, OffsetEnvelope, PiezoPositioner

LIMITS = {
    "a": ChannelLimits(-1.0, 1.0, max_step_volts=0.1, max_slew_volts_per_s=2.0, settle_s=0.3),
    "b": ChannelLimits(-0.5, 4.0, max_step_volts=0.05, max_slew_volts_per_s=1.0),
}


class RecordingSource:
    """A VoltageSource that records its writes; `fail_after` writes succeed, then it fails (`fail_reads` too)."""

    def __init__(self, channels=("a", "b"), volts=None, fail_after=None, fail_reads=False, apply_failed=False):
        self.channels = tuple(channels)
        self.volts = dict(volts or {ch: 0.0 for ch in channels})
        self.writes = []
        self.fail_after = fail_after
        self.fail_reads = fail_reads
        self.apply_failed = apply_failed

    def write_voltage(self, channel, volts):
        if self.fail_after is not None and len(self.writes) >= self.fail_after:
            if self.apply_failed:  # the instrument took it, then the reply was lost
                self.volts[channel] = volts
            raise InstrumentError(f"source: no reply to write of channel {channel}")
        self.writes.append((channel, volts))
        self.volts[channel] = volts

    def read_voltage(self, channel):
        if self.fail_reads:
            raise InstrumentError("source: no reply")
        return self.volts[channel]

    def close(self):
        pass


def envelope(source=None, sleeps=None):
    source = source or RecordingSource()
    return OffsetEnvelope(source, LIMITS, sleep=(sleeps.append if sleeps is not None else lambda s: None)), source


def test_out_of_limit_target_is_refused_before_anything_is_written():
    env, source = envelope()
    with pytest.raises(LimitError, match=r"channel b to \+4\.5 V is outside its limits \[-0\.5, 4\] V; nothing was written"):
        env.set({"a": 0.5, "b": 4.5})
    assert source.writes == []


def test_non_finite_target_is_refused():
    env, source = envelope()
    with pytest.raises(LimitError):
        env.set({"a": float("nan")})
    assert source.writes == []


def test_unknown_channel_is_refused():
    env, _ = envelope()
    with pytest.raises(LimitError, match="no such offset channel 'c'"):
        env.set({"c": 0.0})


def test_long_move_is_ramped_in_steps_no_larger_than_max_step():
    env, source = envelope()
    env.set({"a": 0.95, "b": -0.3})
    last = {"a": 0.0, "b": 0.0}
    for channel, volts in source.writes:
        assert abs(volts - last[channel]) <= LIMITS[channel].max_step_volts + 1e-12
        assert LIMITS[channel].allows(volts)
        last[channel] = volts
    assert last == {"a": 0.95, "b": -0.3}
    assert env.volts == {"a": 0.95, "b": -0.3}


def test_ramp_waits_so_that_no_channel_exceeds_its_slew_rate_then_settles():
    sleeps = []
    env, source = envelope(sleeps=sleeps)
    env.set({"a": 0.4})  # 4 steps of 0.1 V at 2 V/s: 0.05 s between writes
    assert len(source.writes) == 4
    assert sleeps[:-1] == pytest.approx([0.05] * 3)
    assert sleeps[-1] == 0.3  # a's settle time


def test_move_of_both_channels_is_paced_by_the_slower_one():
    sleeps = []
    env, _ = envelope(sleeps=sleeps)
    env.set({"a": 0.1, "b": 0.1})  # b needs 2 steps of 0.05 V at 1 V/s
    assert sleeps[0] == pytest.approx(0.05)


def test_return_to_zero_ramps_back_within_the_steps():
    env, source = envelope()
    env.set({"b": 0.2})
    source.writes.clear()
    env.return_to_zero()
    assert [v for _, v in source.writes] == pytest.approx([0.15, 0.1, 0.05, 0.0])
    assert env.volts == {"a": 0.0, "b": 0.0}


def test_context_manager_returns_to_zero_on_an_exception():
    env, source = envelope()
    with pytest.raises(KeyError):
        with env:
            env.set({"a": -0.3})
            raise KeyError("the agent crashed")
    assert source.volts == {"a": 0.0, "b": 0.0}


def test_connect_refuses_a_channel_found_outside_its_limits():
    with pytest.raises(LimitError, match=r"channel b is at \+4\.2 V, outside its limits"):
        envelope(RecordingSource(volts={"a": 0.0, "b": 4.2}))


def test_connect_refuses_a_source_channel_without_limits():
    with pytest.raises(ValueError, match="no limits configured for channel"):
        OffsetEnvelope(RecordingSource(channels=("a", "b", "c"), volts={"a": 0, "b": 0, "c": 0}), LIMITS)


def test_lost_source_leaves_a_left_behind_error_naming_channel_and_voltage():
    env, source = envelope()
    env.set({"a": 0.3})
    source.fail_after = len(source.writes)
    with pytest.raises(LeftBehindError, match=r"left behind: a at \+0\.3 V") as info:
        env.return_to_zero()
    assert info.value.left == {"a": 0.3}
    assert "by hand" in str(info.value)


def test_failed_write_taken_by_the_instrument_is_read_back_before_returning_to_zero():
    env, source = envelope()
    env.set({"a": 0.2})
    source.fail_after, source.apply_failed = len(source.writes), True
    with pytest.raises(InstrumentError):
        env.set({"a": 0.3})
    assert source.volts["a"] == pytest.approx(0.3) and env.volts["a"] == pytest.approx(0.2)
    source.fail_after = None
    before = len(source.writes)
    env.return_to_zero()
    assert source.writes[before:] == [("a", pytest.approx(0.2)), ("a", pytest.approx(0.1)), ("a", 0.0)]


def test_failed_write_of_an_unreadable_channel_is_rewritten_then_ramped():
    env, source = envelope()
    env.set({"b": 0.05})
    source.fail_after, source.apply_failed = len(source.writes), True
    with pytest.raises(InstrumentError):
        env.set({"b": 0.1})
    source.fail_after, source.fail_reads = None, True
    before = len(source.writes)
    env.return_to_zero()
    assert source.writes[before:] == [("b", 0.05), ("b", 0.0)]


def test_unsure_channel_at_zero_is_still_named_when_the_source_is_lost():
    env, source = envelope(RecordingSource(fail_after=0, apply_failed=True))
    source.fail_reads = True
    with pytest.raises(InstrumentError):
        env.set({"a": 0.05})
    with pytest.raises(LeftBehindError, match=r"left behind: a at \+0 V") as info:
        env.return_to_zero()
    assert info.value.left == {"a": 0.0}


def xyz_envelope():
    source = RecordingSource(channels=("x", "y", "z"), volts={"x": 0, "y": 0, "z": 0})
    return OffsetEnvelope(source, {ch: LIMITS["a"] for ch in "xyz"}, sleep=lambda s: None), source


def test_one_lost_instrument_does_not_keep_the_other_channels_up():
    class HalfLost(RecordingSource):
        lost = False

        def write_voltage(self, channel, volts):
            if channel == "b" and self.lost:
                raise InstrumentError("b's instrument: lost")
            super().write_voltage(channel, volts)

    env, source = envelope(HalfLost())
    env.set({"a": 0.3, "b": 0.1})
    source.lost = True
    with pytest.raises(LeftBehindError, match=r"left behind: b at \+0\.1 V") as info:
        env.return_to_zero()
    assert info.value.left == {"b": 0.1}
    assert source.volts["a"] == 0.0


def test_positioner_converts_angstrom_to_volts_by_each_axis_calibration():
    env, source = xyz_envelope()
    positioner = PiezoPositioner(env, {"x": Axis("x", 20.0), "y": Axis("y", -20.0), "z": Axis("z", 5.0)})
    positioner.move_to((1.0, 1.0, 2.0))
    assert source.volts == pytest.approx({"x": 0.05, "y": -0.05, "z": 0.4})
    assert positioner.position() == pytest.approx((1.0, 1.0, 2.0))
    assert positioner.max_step_angstrom() == pytest.approx(0.5)
    positioner.return_to_origin()
    assert positioner.position() == (0.0, 0.0, 0.0)


def test_positioner_refuses_a_move_beyond_a_limit_without_writing():
    env, source = xyz_envelope()
    positioner = PiezoPositioner(env, {"x": Axis("x", 20.0), "y": Axis("y", 20.0), "z": Axis("z", 5.0)})
    with pytest.raises(LimitError):
        positioner.move_to((0.0, 0.0, 6.0))  # 1.2 V > 1 V
    assert source.writes == []
