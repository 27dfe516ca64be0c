"""benchmark/pretrained.py: `simulate --save-agent` writes the first run to succeed, the same bytes each time."""

import time

import yaml

from drivers.simulated.tip import SimulatedTip
from nanofab_cli.benchmark import campaign
from nanofab_cli.store import TipStore


def saved_files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_the_same_command_writes_the_same_pretrained_agent_byte_for_byte(tmp_path):
    settings = campaign.SimulateSettings(runs=2, seed=4, tip_strength=2.5, max_episodes=8)
    tip = campaign.simulated_tip(settings)
    first, second = tmp_path / "first", tmp_path / "second"
    assert campaign.run(settings, tip, save_agent_to=first).saved_agent
    time.sleep(2.1)  # past a second and zip's 2-second time resolution: a time written would differ
    assert campaign.run(settings, tip, save_agent_to=second).saved_agent
    files = saved_files(first)
    assert set(files) == {"CURRENT", "gen-000001/meta.yaml", "gen-000001/weights.pt", "gen-000001/experience.npz",
                          "gen-000001/episodes.json"}
    assert files == saved_files(second)
    meta = yaml.safe_load(files["gen-000001/meta.yaml"])
    assert meta["created"] is None and meta["saved"] is None and meta["experiments"][0]["ended"] is None
    assert meta["experiments"][0]["settings"]["seed"] == 4


def test_a_saved_pretrained_agent_loads_and_a_tips_profile_still_records_its_times(tmp_path):
    settings = campaign.SimulateSettings(runs=2, seed=4, tip_strength=2.5, max_episodes=8)
    assert campaign.run(settings, SimulatedTip(strength=2.5), save_agent_to=tmp_path / "p").saved_agent
    memory = TipStore(tmp_path / "p", "pretrained").load()
    assert memory.agent_kind == "q-network" and int(memory.agent_state["episodes"][0]) >= 1
    memory.tip, memory.created = "D", "2026-12-15T00:00:00+00:00"
    folder = TipStore.for_tip(tmp_path, "D").save(memory)
    assert yaml.safe_load((folder / "meta.yaml").read_text())["saved"] is not None
