import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.errors import InstrumentError, LimitError
from drivers.factory import open_microscope
from drivers.keysight_b2900 import B2900Source
from drivers.safety import Axis, ChannelLimits, LeftBehindError, OffsetEnvelope, PiezoPositioner
from drivers.transport import ScriptedTransport
from labtools import voltage_writes

LIMITS = {
    "a": ChannelLimits(-1.0, 1.0, max_step=0.1, max_slew_per_s=2.0, settle_s=0.3),
    "b": ChannelLimits(-0.5, 4.0, max_step=0.05, max_slew_per_s=1.0),
}


class FakeClock:
    """A monotonic clock that only `sleep` (and `advance`, the caller's own work) moves on."""

    def __init__(self):
        self.now = 0.0
        self.sleeps = []

    def __call__(self):
        return self.now

    def sleep(self, seconds):
        assert seconds >= 0
        self.sleeps.append(seconds)
        self.now += seconds

    def advance(self, seconds):
        self.now += seconds


class RecordingSource:
    """A SetpointSource in V that records its writes; `fail_after` writes succeed, then it fails (`fail_reads` too).

    `silent`: from `fail_after` on only confirmed writes fail (a silent instrument that still obeys).
    With a `clock`, each write is also recorded with the clock's time when it started and when it ended.
    """

    unit = "V"

    def __init__(self, channels=("a", "b"), volts=None, fail_after=None, fail_reads=False, apply_failed=False,
                 silent=False, clock=None, latency_s=0.0):
        self.channels = tuple(channels)
        self.volts = dict(volts or {ch: 0.0 for ch in channels})
        self.writes = []
        self.confirmed = []
        self.fail_after = fail_after
        self.fail_reads = fail_reads
        self.apply_failed = apply_failed
        self.silent = silent
        self.clock = clock
        self.latency_s = latency_s
        self.timed = []  # (channel, volts the output took, start, end)

    def write_setpoint(self, channel, volts, confirm=True):
        start = self.clock() if self.clock else 0.0
        if self.clock:
            self.clock.advance(self.latency_s)
        end = self.clock() if self.clock else 0.0
        failing = self.fail_after is not None and len(self.writes) >= self.fail_after and (confirm or not self.silent)
        if failing:
            if self.apply_failed:  # the instrument took it, then the reply was lost
                self.volts[channel] = volts
                self.timed.append((channel, volts, start, end))
            raise InstrumentError(f"source: no reply to write of channel {channel}")
        self.writes.append((channel, volts))
        self.confirmed.append(confirm)
        self.volts[channel] = volts
        self.timed.append((channel, volts, start, end))

    def read_setpoint(self, channel):
        if self.fail_reads:
            raise InstrumentError("source: no reply")
        return self.volts[channel]

    def close(self):
        pass


def envelope(source=None, sleeps=None, clock=None):
    source = source or RecordingSource()
    if clock is not None:
        return OffsetEnvelope(source, LIMITS, sleep=clock.sleep, clock=clock), source
    return OffsetEnvelope(source, LIMITS, sleep=(sleeps.append if sleeps is not None else lambda s: None)), source


def assert_within_slew(timed, limits, start_volts=None, connected_at=0.0):
    """Between any two consecutive levels a channel's output took, the change is within its slew rate,
    counted from the end of the earlier write to the start of the later one (the worst case)."""
    last = {ch: (v, connected_at) for ch, v in (start_volts or {ch: 0.0 for ch in limits}).items()}
    for channel, volts, start, end in timed:
        before, at = last[channel]
        assert abs(volts - before) <= limits[channel].max_slew_per_s * (start - at) + 1e-12, \
            (channel, before, volts, start - at)
        last[channel] = (volts, end)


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
        assert abs(volts - last[channel]) <= LIMITS[channel].max_step + 1e-12
        assert LIMITS[channel].allows(volts)
        last[channel] = volts
    assert last == {"a": 0.95, "b": -0.3}
    assert env.setpoints == {"a": 0.95, "b": -0.3}


def test_ramp_waits_so_that_no_channel_exceeds_its_slew_rate_then_settles():
    clock = FakeClock()
    env, source = envelope(RecordingSource(clock=clock), clock=clock)
    env.set({"a": 0.4})  # 4 steps of 0.1 V at 2 V/s: 0.05 s between writes
    assert len(source.writes) == 4
    # The level found at connect counts as written then: the first write waits too.
    assert clock.sleeps[:-1] == pytest.approx([0.05] * 4)
    assert clock.sleeps[-1] == 0.3  # a's settle time


def test_move_of_both_channels_is_paced_by_the_slower_one():
    clock = FakeClock()
    env, source = envelope(RecordingSource(clock=clock), clock=clock)
    env.set({"a": 0.1, "b": 0.1})  # b needs 2 steps of 0.05 V at 1 V/s; a would go in 2 of 0.025 s
    b_times = [start for channel, _, start, _ in source.timed if channel == "b"]
    assert b_times == pytest.approx([0.05, 0.10])
    assert_within_slew(source.timed, LIMITS)


def test_the_slew_holds_across_moves_whatever_the_caller_does_between_them():
    clock = FakeClock()
    env, source = envelope(RecordingSource(clock=clock), clock=clock)
    env.set({"b": 0.05})
    clock.advance(0.01)  # a current reading: shorter than the 0.05 s a 0.05 V step needs at 1 V/s
    env.set({"b": 0.1})
    [(_, _, first, _), (_, _, second, _)] = source.timed
    assert second - first == pytest.approx(0.05)
    clock.advance(1.0)  # long enough: the next write need not wait
    before = clock.now
    env.set({"b": 0.05})
    assert source.timed[-1][2] == before


def test_ramp_plan_writes_and_waits_nothing():
    clock = FakeClock()
    env, source = envelope(RecordingSource(clock=clock), clock=clock)
    plan = env.ramp_plan({"a": 0.25, "b": -0.1})
    assert plan == env.ramp_plan({"a": 0.25, "b": -0.1})
    assert [step["a"] for step in plan] == pytest.approx([0.25 / 3, 0.5 / 3, 0.25])  # 3 steps: a needs 3
    assert source.writes == [] and clock.sleeps == [] and env.setpoints == {"a": 0.0, "b": 0.0}


_level = {"a": st.floats(-1.0, 1.0), "b": st.floats(-0.5, 4.0)}
_move = st.tuples(
    st.fixed_dictionaries({}, optional=_level),   # the channels a move sets, and where to
    st.sampled_from([0.0, 0.0, 1e-4, 0.003, 0.02, 0.2]),  # what the caller does before the move, s
)


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(moves=st.lists(_move, max_size=8), latency_s=st.sampled_from([0.0, 1e-4, 0.004]),
       fail_at=st.none() | st.integers(0, 60), apply_failed=st.booleans(), silent=st.booleans())
def test_no_sequence_of_moves_exceeds_any_channel_slew_rate(moves, latency_s, fail_at, apply_failed, silent):
    clock = FakeClock()
    source = RecordingSource(clock=clock, latency_s=latency_s, fail_after=fail_at, apply_failed=apply_failed,
                             silent=silent)
    env = OffsetEnvelope(source, LIMITS, sleep=clock.sleep, clock=clock)
    try:
        for targets, pause_s in moves:
            clock.advance(pause_s)
            env.set(targets)
    except InstrumentError:
        pass
    clock.advance(0.001)
    try:
        env.return_to_zero()
    except LeftBehindError:
        pass
    assert_within_slew(source.timed, LIMITS)
    last = {"a": 0.0, "b": 0.0}
    for channel, volts, _, _ in source.timed:
        assert abs(volts - last[channel]) <= LIMITS[channel].max_step + 1e-9
        last[channel] = volts


def test_return_to_zero_ramps_back_within_the_steps():
    env, source = envelope()
    env.set({"b": 0.2})
    source.writes.clear()
    env.return_to_zero()
    assert [v for _, v in source.writes] == pytest.approx([0.15, 0.1, 0.05, 0.0])
    assert env.setpoints == {"a": 0.0, "b": 0.0}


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
    assert source.volts["a"] == pytest.approx(0.3) and env.setpoints["a"] == pytest.approx(0.2)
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

        def write_setpoint(self, channel, volts):
            if channel == "b" and self.lost:
                raise InstrumentError("b's instrument: lost")
            super().write_setpoint(channel, volts)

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


# --- a silent or garbling instrument: ramped to zero by writes alone, then reported


def test_a_silent_instrument_is_ramped_to_zero_by_writes_alone_then_named_as_unconfirmed():
    clock = FakeClock()
    env, source = envelope(RecordingSource(clock=clock), clock=clock)
    env.set({"a": 0.3, "b": 0.1})
    source.fail_after, source.silent = len(source.writes), True  # from now on every confirmed write fails
    with pytest.raises(InstrumentError):
        env.set({"a": 0.4})
    before = len(source.writes)
    with pytest.raises(LeftBehindError) as info:
        env.return_to_zero()
    assert source.volts == {"a": 0.0, "b": 0.0}  # it obeyed
    blind = source.writes[before:]
    assert not any(source.confirmed[before:])  # writes alone: nothing asks the instrument anything
    # Each channel whose last write failed is first sent its last level again, then both are ramped together.
    assert [v for ch, v in blind if ch == "a"] == pytest.approx([0.3, 0.2, 0.1, 0.0])  # the same steps ...
    assert [v for ch, v in blind if ch == "b"] == pytest.approx([0.1, 0.2 / 3, 0.1 / 3, 0.0])
    assert_within_slew(source.timed, LIMITS)  # ... and the same pacing
    assert info.value.left == {"a": 0.0, "b": 0.0}
    assert info.value.confirmed == {"a": 0.3, "b": 0.1} and info.value.sent_to_zero == {"a", "b"}
    message = str(info.value)
    assert "a at +0 V (sent by writes alone, not confirmed; last confirmed +0.3 V)" in message
    assert "b at +0 V (sent by writes alone, not confirmed; last confirmed +0.1 V)" in message
    assert message.endswith("Check that these outputs read 0 V, or set them to 0 V by hand, before touching the tip.")


def test_after_a_return_by_writes_alone_a_second_return_reports_again_and_moves_nothing():
    env, source = envelope(RecordingSource())
    env.set({"a": 0.2})
    source.fail_after, source.silent, source.fail_reads = len(source.writes), True, True
    with pytest.raises(LeftBehindError):
        env.return_to_zero()
    writes = list(source.writes)
    with pytest.raises(LeftBehindError, match=r"a at \+0 V \(sent by writes alone, not confirmed; last confirmed \+0\.2 V\)"):
        env.return_to_zero()  # e.g. the microscope closing after the engine's own return
    with pytest.raises(LimitError, match="not confirmed"):
        env.set({"a": 0.1})
    assert source.writes == writes


def test_once_the_instrument_answers_again_its_setpoint_is_taken_and_the_return_confirmed():
    env, source = envelope(RecordingSource())
    env.set({"a": 0.2})
    source.fail_after, source.silent = len(source.writes), True
    with pytest.raises(LeftBehindError):
        env.return_to_zero()
    source.volts["a"] = 0.1  # say it took only part of the ramp
    source.fail_after = None
    env.return_to_zero()
    assert source.volts["a"] == 0.0 and source.writes[-1] == ("a", 0.0) and source.confirmed[-1]


def test_a_source_that_takes_no_write_at_all_is_named_at_its_last_confirmed_level():
    env, source = envelope()
    env.set({"a": 0.3})
    source.fail_after = len(source.writes)  # writes alone fail too
    with pytest.raises(LeftBehindError) as info:
        env.return_to_zero()
    assert info.value.left == {"a": 0.3} and info.value.sent_to_zero == set()
    assert "a at +0.3 V (writes alone failed too)" in str(info.value)
    assert str(info.value).endswith("Set these outputs to 0 V by hand before touching the tip.")


def test_a_b2900_that_garbles_is_sent_the_ramp_to_zero_with_no_query_at_all():
    no_error, lost = '+0,"No error"', InstrumentError("piezo_z: no reply to ':SYST:ERR?' within 300 ms")
    transport = ScriptedTransport([
        (":SOUR1:VOLT?", "+0.000000E+00"),  # connect
        (":SOUR1:VOLT 1.000000E-02", None), (":SYST:ERR?", no_error),
        (":SOUR1:VOLT 2.000000E-02", None), (":SYST:ERR?", "\x15#?garbage"),  # taken, or not
        (":SOUR1:VOLT?", lost),  # return to zero: what is the setpoint?
        (":SOUR1:VOLT 1.000000E-02", None), (":SYST:ERR?", lost),  # the last confirmed level, confirmed: no
        (":SOUR1:VOLT 1.000000E-02", None), (":SYST:ERR?", lost),  # the channel alone: no
        (":SOUR1:VOLT 1.000000E-02", None), (":SOUR1:VOLT 0.000000E+00", None),  # writes alone
    ], name="piezo_z")
    source = B2900Source(transport, {"1": 1.0})
    env = OffsetEnvelope(source, {"1": ChannelLimits(-1.0, 1.0, 0.01, 1000.0)}, sleep=lambda s: None)
    with pytest.raises(InstrumentError, match="garbled reply"):
        env.set({"1": 0.02})
    with pytest.raises(LeftBehindError, match=r"no reply to ':SYST:ERR\?'.*left behind: 1 at \+0 V \(sent by writes "
                                              r"alone, not confirmed; last confirmed \+0\.01 V\)"):
        env.return_to_zero()
    transport.assert_done()


@pytest.mark.parametrize("kind", ["timeout", "garbage"], ids=["silent", "garbling"])
def test_a_silent_or_garbling_source_of_the_virtual_lab_ends_at_zero(lab, tmp_path, kind):
    microscope = open_microscope(lab.station, audit_path=tmp_path / "audit.log")
    microscope.positioner.move_to((0.4, -0.4, 1.0))
    lab.inject(kind, "piezo_z", count=None)  # every query from now on: no reply, or garbage
    with pytest.raises(InstrumentError):
        microscope.positioner.move_to((0.4, -0.4, 1.5))
    with pytest.raises(LeftBehindError) as info:
        microscope.close()
    assert info.value.sent_to_zero == {"piezo_z:1"} and set(info.value.left) == {"piezo_z:1"}
    assert "piezo_z:1 at +0 V (sent by writes alone, not confirmed; last confirmed +0." in str(info.value)
    for axis in lab.station.axes.values():
        assert lab.output_volts(axis.instrument, axis.channel) == 0.0, axis.channel_id
    z_writes = [v for _, v in voltage_writes(tmp_path / "audit.log")["piezo_z:1"]]
    assert z_writes[-1] == 0.0 and max(abs(b - a) for a, b in zip(z_writes, z_writes[1:])) <= 0.01 + 1e-6


# --- the same envelope in another unit: a source that takes metres (a controller positioning the tip itself)

METRE_LIMITS = {  # LIMITS scaled by 1e-9: the same moves, 1 V -> 1 nm
    "a": ChannelLimits(-1.0e-9, 1.0e-9, max_step=1.0e-10, max_slew_per_s=2.0e-9, settle_s=0.3, unit="m"),
    "b": ChannelLimits(-0.5e-9, 4.0e-9, max_step=0.5e-10, max_slew_per_s=1.0e-9, unit="m"),
}


class MetreSource(RecordingSource):
    """A SetpointSource in metres that records its writes (as RecordingSource does)."""

    unit = "m"


def metre_envelope(source=None, clock=None):
    source = source or MetreSource(clock=clock)
    return OffsetEnvelope(source, METRE_LIMITS, sleep=clock.sleep if clock else (lambda s: None),
                          clock=clock or (lambda: 0.0)), source


def test_an_envelope_in_metres_refuses_a_target_outside_its_limits_in_metres_before_writing():
    env, source = metre_envelope()
    with pytest.raises(LimitError, match=r"channel b to \+4\.5e-09 m is outside its limits \[-5e-10, 4e-09\] m; "
                                         r"nothing was written"):
        env.set({"a": 0.5e-9, "b": 4.5e-9})
    assert source.writes == []


def test_an_envelope_in_metres_refuses_at_connect_a_channel_found_outside_its_limits():
    with pytest.raises(LimitError, match=r"channel b is at \+4\.2e-09 m, outside its limits \[-5e-10, 4e-09\] m"):
        metre_envelope(MetreSource(volts={"a": 0.0, "b": 4.2e-9}))


def test_an_envelope_in_metres_ramps_in_steps_no_larger_than_its_max_step_and_paces_by_its_slew():
    clock = FakeClock()
    env, source = metre_envelope(clock=clock)
    env.set({"a": 0.4e-9})  # 4 steps of 0.1 nm at 2 nm/s: 0.05 s between writes, as in volts
    assert [v for _, v in source.writes] == pytest.approx([0.1e-9, 0.2e-9, 0.3e-9, 0.4e-9], abs=1e-21)
    assert clock.sleeps[:-1] == pytest.approx([0.05] * 4) and clock.sleeps[-1] == 0.3
    env.set({"a": 0.95e-9, "b": -0.3e-9})
    last = {"a": 0.0, "b": 0.0}
    for channel, level in source.writes:
        assert abs(level - last[channel]) <= METRE_LIMITS[channel].max_step * (1 + 1e-9)
        assert METRE_LIMITS[channel].allows(level)
        last[channel] = level
    assert env.setpoints == {"a": 0.95e-9, "b": -0.3e-9}
    assert_within_slew(source.timed, METRE_LIMITS)


def test_the_last_check_before_a_write_holds_at_the_scale_of_metres():
    # An absolute tolerance in volts (1e-9) would let a write of 20 steps of 0.5 Å through: it is a step's fraction.
    env, source = metre_envelope()
    with pytest.raises(LimitError, match="internal: refused"):
        env._write("b", 2 * METRE_LIMITS["b"].max_step)
    assert not METRE_LIMITS["b"].allows(METRE_LIMITS["b"].maximum + 1e-12)  # 0.01 Å past the limit is outside
    assert source.writes == []


@settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(moves=st.lists(st.tuples(st.fixed_dictionaries({}, optional={"a": st.floats(-1.0e-9, 1.0e-9),
                                                                    "b": st.floats(-0.5e-9, 4.0e-9)}),
                                st.sampled_from([0.0, 1e-4, 0.02, 0.2])), max_size=6),
       fail_at=st.none() | st.integers(0, 60), silent=st.booleans())
def test_no_sequence_of_moves_in_metres_exceeds_a_step_or_a_slew_and_all_ends_at_zero(moves, fail_at, silent):
    clock = FakeClock()
    source = MetreSource(clock=clock, latency_s=1e-4, fail_after=fail_at, silent=silent)
    env = OffsetEnvelope(source, METRE_LIMITS, sleep=clock.sleep, clock=clock)
    try:
        for targets, pause_s in moves:
            clock.advance(pause_s)
            env.set(targets)
    except InstrumentError:
        pass
    try:
        env.return_to_zero()
    except LeftBehindError as exc:
        assert all(ch in source.channels for ch in exc.left) and exc.unit == "m"
    else:  # at zero, but for a residue below a billionth of a step, which no ramp writes (as in volts)
        assert all(abs(level) <= METRE_LIMITS[ch].max_step * 1e-9 for ch, level in source.volts.items())
    assert_within_slew(source.timed, METRE_LIMITS)
    last = {"a": 0.0, "b": 0.0}
    for channel, level, _, _ in source.timed:
        assert abs(level - last[channel]) <= METRE_LIMITS[channel].max_step * (1 + 1e-7)
        assert METRE_LIMITS[channel].allows(level)
        last[channel] = level


def test_an_envelope_in_metres_returns_to_zero_in_its_steps_and_names_what_is_left_in_metres():
    env, source = metre_envelope()
    env.set({"b": 0.2e-9})
    source.writes.clear()
    env.return_to_zero()
    assert [v for _, v in source.writes] == pytest.approx([0.15e-9, 0.1e-9, 0.05e-9, 0.0], abs=1e-21)
    env.set({"a": 0.3e-9})
    source.fail_after, source.silent = len(source.writes), True  # silent, but it obeys writes alone
    with pytest.raises(LeftBehindError) as info:
        env.return_to_zero()
    assert source.volts == {"a": 0.0, "b": 0.0}
    message = str(info.value)
    assert "a at +0 m (sent by writes alone, not confirmed; last confirmed +3e-10 m)" in message
    assert message.endswith("Check that these outputs read 0 m, or set them to 0 m by hand, before touching the tip.")
    with pytest.raises(LimitError, match="was sent to 0 m by writes alone"):
        env.set({"a": 0.1e-9})


def test_limits_in_volts_are_refused_for_a_source_in_metres():
    with pytest.raises(ValueError, match=r"the limits of channel\(s\) a, b are in V, but the source takes m"):
        OffsetEnvelope(MetreSource(), LIMITS)
    with pytest.raises(ValueError, match="must include 0 m, the origin"):
        ChannelLimits(1e-10, 1e-9, max_step=1e-11, max_slew_per_s=1e-9, unit="m")


@pytest.mark.parametrize("unit, angstrom_per_unit", [("m", 1e10), ("Å", 1.0)])
def test_the_positioner_maps_angstrom_to_a_controller_unit_by_its_angstrom_per_unit(unit, angstrom_per_unit):
    class Source(RecordingSource):
        pass

    Source.unit = unit
    scale = 1.0 / angstrom_per_unit  # one Å in the source's unit
    source = Source(channels=("x", "y", "z"), volts={"x": 0, "y": 0, "z": 0})
    limits = ChannelLimits(-10 * scale, 10 * scale, max_step=0.5 * scale, max_slew_per_s=100 * scale, unit=unit)
    env = OffsetEnvelope(source, {ch: limits for ch in "xyz"}, sleep=lambda s: None)
    positioner = PiezoPositioner(env, {a: Axis(a, angstrom_per_unit) for a in "xyz"})
    positioner.move_to((1.0, -1.0, 2.0))
    assert source.volts == pytest.approx({"x": scale, "y": -scale, "z": 2 * scale})
    assert positioner.position() == pytest.approx((1.0, -1.0, 2.0))
    assert positioner.read_back() == pytest.approx((1.0, -1.0, 2.0))
    assert positioner.max_step_angstrom() == pytest.approx(0.5)
    with pytest.raises(LimitError, match=rf"to \+{11 * scale:.6g} {unit} is outside its limits"):
        positioner.move_to((0.0, 0.0, 11.0))
    positioner.return_to_origin()
    assert source.volts == {"x": 0.0, "y": 0.0, "z": 0.0}
