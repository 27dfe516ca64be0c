"""--tip-changes and --drift on the command line: simulate and lift on the simulated microscope take them."""

import pytest

from nanofab_cli.store import TipStore
from tests.cli.helpers import nanofab, one_error_line


@pytest.mark.parametrize("args, fragment", [
    (["--tip-changes", "1.5"], "--tip-changes"),
    (["--tip-changes", "often"], "--tip-changes"),
    (["--drift", "-0.01"], "--drift"),
    (["--drift", "nan"], "--drift"),
])
def test_simulate_refuses_a_change_or_drift_out_of_bounds_in_one_line(tmp_path, args, fragment):
    result = nanofab("simulate", "--runs", "1", "--max-episodes", "1", *args, "--out", str(tmp_path / "r.json"))
    one_error_line(result, fragment)
    assert not (tmp_path / "r.json").exists()


def test_lift_refuses_the_simulated_tips_options_at_real_instruments_and_sends_nothing(tmp_path):
    station = tmp_path / "station.yaml"
    station.write_text("not read: the refusal comes first\n")
    result = nanofab("lift", "--tip", "D", "--agent", "fresh", "--profiles", str(tmp_path), "--station", str(station),
                     "--tip-changes", "0.1", "--turn", "20")
    one_error_line(result, "--turn, --tip-changes", "--station")
    assert not (tmp_path / "tips" / "D").exists()


def test_a_rehearsal_records_each_change_of_the_apex_with_its_episode_and_tells_the_operator(tmp_path):
    result = nanofab("lift", "--tip", "C", "--agent", "fresh", "--profiles", str(tmp_path), "--seed", "2",
                     "--tip-strength", "0.9", "--max-episodes", "3", "--tip-changes", "1", "--drift", "0.005")
    assert result.returncode in (0, 1), result.stderr
    assert "the apex changes before an episode with probability 1" in result.stdout
    assert "the apex changed before this episode" in " ".join(result.stdout.split())
    memory = TipStore.for_tip(tmp_path, "C").load()
    changed = [(e["episode"], [c["episode"] for c in e.get("simulated_tip_changes", [])]) for e in memory.episodes]
    assert changed[0] == (1, []) and all(episode == [number] for number, episode in changed[1:])
    recorded = memory.experiments[-1]["settings"]["simulated_tip"]
    assert (recorded["tip_changes"], recorded["drift"]) == (1.0, 0.005)
