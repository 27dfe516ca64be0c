"""The slew limit is a rate over time, whatever the caller does: read on the audit log of a whole `lift`.

Within one move the envelope always paced its writes; between moves (an agent step, a current reading,
a return to the origin, a new episode) it did not, and the first write of a move could follow the last
one of the previous move after only a current reading (7 V/s at a 1 V/s limit). Here a full lift runs
on the virtual lab at 1 V/s and every pair of consecutive writes of each channel in the audit log must
be within the limit.
"""

from __future__ import annotations

from tests.cli.helpers import nanofab
from tests.cli.lab import (
    AUDIT_RESOLUTION_S,
    WIDE_TIP,
    audit_logs,
    outputs,
    running_lab,
    timed_voltage_writes_in_audit,
    write_station,
)

SLEW_VOLTS_PER_S = 1.0
TEXT_RESOLUTION_VOLTS = 1e-6
"""The B2900 preset writes 7 significant digits: levels up to 4 V are exact to 1 µV in the log."""


def worst_rates(writes: dict[str, list[tuple[float, float]]]) -> dict[str, float]:
    """Per channel, the fastest change between consecutive writes, V/s, each interval taken at its longest
    reading under the log's resolution and each level at its smallest under the text's."""
    worst = {}
    for channel, timed in writes.items():
        rates = [max(abs(v2 - v1) - TEXT_RESOLUTION_VOLTS, 0.0) / (t2 - t1 + AUDIT_RESOLUTION_S)
                 for (t1, v1), (t2, v2) in zip(timed, timed[1:])]
        worst[channel] = max(rates)
    return worst


def test_no_two_consecutive_writes_of_a_whole_lift_exceed_the_slew_limit(tmp_path):
    profiles = tmp_path / "profiles"

    def slow(data):
        for axis in data["axes"].values():
            axis["max_slew_volts_per_s"] = SLEW_VOLTS_PER_S

    with running_lab(tip_strength=WIDE_TIP) as lab:
        station = write_station(lab, tmp_path / "station.yaml", slow)
        result = nanofab("lift", "--station", str(station), "--tip", "D", "--profiles", str(profiles), "--seed", "0",
                         "--agent", "fresh", "--max-episodes", "4", timeout=120)
        assert result.returncode in (0, 1), (result.stdout, result.stderr)  # success, or the episode limit
        assert all(volts == 0.0 for volts in outputs(lab).values())
    [audit] = audit_logs(profiles, "D")
    writes = timed_voltage_writes_in_audit(audit)
    assert sum(len(w) for w in writes.values()) > 500, "too few writes to say anything"
    worst = worst_rates(writes)
    assert all(rate <= SLEW_VOLTS_PER_S for rate in worst.values()), worst
