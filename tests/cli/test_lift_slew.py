"""The slew limit is a rate over time, whatever the caller does: read on the audit log of a whole `lift`.

Within one move the envelope always paced its writes; between moves (an agent step, a current reading,
a return to the origin, a new episode) it did not, and the first write of a move could follow the last
one of the previous move after only a current reading (7 V/s at a 1 V/s limit). Here a full lift runs
on the virtual lab at 1 V/s and every pair of consecutive writes of each channel in the audit log must
be within the limit.

The figure, for any slew, from the command line (a lift to success, or to --max-episodes):
    PYTHONPATH=$PWD python -m tests.cli.test_lift_slew --slew 1.0
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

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


def rates(writes: dict[str, list[tuple[float, float]]]) -> dict[str, list[float]]:
    """Per channel, the rate of each change between consecutive writes, V/s, each interval taken at its
    longest reading under the log's resolution and each change at its smallest under the text's."""
    return {channel: [max(abs(v2 - v1) - TEXT_RESOLUTION_VOLTS, 0.0) / (t2 - t1 + AUDIT_RESOLUTION_S)
                      for (t1, v1), (t2, v2) in zip(timed, timed[1:]) if v2 != v1]
            for channel, timed in writes.items()}


def lift_on_the_lab(folder: Path, slew_volts_per_s: float, max_episodes: int):
    """A fresh agent's lift of a wide tip on the virtual lab at this slew: the run, its voltage writes
    as the audit log has them, and the lab's outputs at its end."""
    profiles = folder / "profiles"

    def slew(data):
        for axis in data["axes"].values():
            axis["max_slew_volts_per_s"] = slew_volts_per_s

    with running_lab(tip_strength=WIDE_TIP) as lab:
        station = write_station(lab, folder / "station.yaml", slew)
        result = nanofab("lift", "--station", str(station), "--tip", "D", "--profiles", str(profiles), "--seed", "0",
                         "--agent", "fresh", "--max-episodes", str(max_episodes), timeout=600)
        ended_at = outputs(lab)
    [audit] = audit_logs(profiles, "D")
    return result, timed_voltage_writes_in_audit(audit), ended_at


def test_no_two_consecutive_writes_of_a_whole_lift_exceed_the_slew_limit(tmp_path):
    result, writes, ended_at = lift_on_the_lab(tmp_path, SLEW_VOLTS_PER_S, max_episodes=4)
    assert result.returncode in (0, 1), (result.stdout, result.stderr)  # success, or the episode limit
    assert all(volts == 0.0 for volts in ended_at.values()), ended_at
    assert sum(len(w) for w in writes.values()) > 500, "too few writes to say anything"
    worst = {channel: max(found) for channel, found in rates(writes).items()}
    assert all(rate <= SLEW_VOLTS_PER_S for rate in worst.values()), worst


def main() -> None:
    parser = argparse.ArgumentParser(description="The worst slew over consecutive writes of a lift on the virtual lab.")
    parser.add_argument("--slew", type=float, default=SLEW_VOLTS_PER_S, help="max_slew_volts_per_s of every axis")
    parser.add_argument("--max-episodes", type=int, default=150)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        result, writes, _ = lift_on_the_lab(Path(folder), args.slew, args.max_episodes)
    found = [rate for channel_rates in rates(writes).values() for rate in channel_rates]
    print(f"lift exit {result.returncode}; {len(found)} voltage changes at max_slew_volts_per_s {args.slew:g}: "
          f"{sum(rate > args.slew for rate in found)} faster than it, median {statistics.median(found):.3g} V/s, "
          f"worst {max(found):.3g} V/s")
    for channel, channel_rates in rates(writes).items():
        print(f"  {channel}: {len(channel_rates)} changes, worst {max(channel_rates):.3g} V/s")


if __name__ == "__main__":
    main()
