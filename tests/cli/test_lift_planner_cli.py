"""lift with the corridor planner: a tip's kind of agent is chosen once, kept, and resumed like the Q-agent's."""

import sys
from pathlib import Path

import torch

from nanofab_cli.agent.planner_config import PlannerConfig
from nanofab_cli.store import TipStore
from tests.cli.helpers import kill_mid_episode, nanofab, one_error_line


def test_a_new_tip_gets_the_kind_asked_for_and_keeps_it(tmp_path):
    result = nanofab("lift", "--tip", "C", "--agent-kind", "corridor-planner", "--profiles", str(tmp_path),
                     "--seed", "2", "--max-episodes", "3")
    assert result.returncode in (0, 1), result.stderr
    assert "new memory from the fresh corridor-planner agent" in result.stdout
    store = TipStore.for_tip(tmp_path, "C")
    memory = store.load()
    assert memory.agent_kind == "corridor-planner"
    assert sorted(p.name for p in store.current_generation().iterdir()) == \
        ["belief.pt", "episodes.json", "evidence.npz", "meta.yaml"]
    assert int(memory.agent_state["episodes"][0]) == len(memory.episodes)
    before = {p.name: p.read_bytes() for p in store.current_generation().iterdir()}

    refused = nanofab("lift", "--tip", "C", "--agent-kind", "q-network", "--profiles", str(tmp_path))
    one_error_line(refused, "tip C has a memory of the corridor-planner agent, and a tip keeps its kind of agent; "
                            "pass --agent fresh --replace-memory")
    assert {p.name: p.read_bytes() for p in store.current_generation().iterdir()} == before

    # Without --agent-kind the tip goes on with its own kind.
    again = nanofab("lift", "--tip", "C", "--profiles", str(tmp_path), "--seed", "2", "--max-episodes", "5")
    assert again.returncode in (0, 1), again.stderr
    assert store.load().agent_kind == "corridor-planner"

    replaced = nanofab("lift", "--tip", "C", "--agent", "fresh", "--replace-memory", "--agent-kind", "q-network",
                       "--profiles", str(tmp_path), "--max-episodes", "1")
    assert replaced.returncode in (0, 1), replaced.stderr
    assert "memory replaced by the fresh q-network agent (the episode log is kept, without the corridor-planner" \
           in replaced.stdout
    replaced_memory = store.load()
    assert replaced_memory.agent_kind == "q-network" and len(replaced_memory.episodes) >= 5


def test_a_pretrained_planner_starts_from_the_shipped_ones_evidence_as_another_tips(tmp_path):
    shipped = TipStore(Path(__file__).resolve().parents[2] / "profiles" / "pretrained-corridor-planner",
                       "pretrained").load()
    shipped_rows = shipped.agent_state["recorded"].shape[1]
    result = nanofab("lift", "--tip", "P", "--agent", "pretrained", "--agent-kind", "corridor-planner",
                     "--profiles", str(tmp_path), "--seed", "1", "--max-episodes", "1")
    assert result.returncode in (0, 1), result.stderr
    memory = TipStore.for_tip(tmp_path, "P").load()
    assert memory.agent_kind == "corridor-planner" and memory.origin == "pretrained"
    recorded = memory.agent_state["recorded"][0]
    assert shipped_rows > 0 and recorded[:shipped_rows].tolist() == [-1] * shipped_rows  # inherited, every row
    assert recorded[shipped_rows:].tolist() == [0]  # and this tip's one episode after them
    assert torch.equal(memory.agent_state["trail"][:, :shipped_rows], shipped.agent_state["trail"])


def test_a_pretrained_planner_that_is_not_there_is_one_line(tmp_path):
    result = nanofab("lift", "--tip", "P", "--agent", "pretrained", "--agent-kind", "corridor-planner",
                     "--profiles", str(tmp_path), env={"NANOFAB_PRETRAINED": str(tmp_path / "none")})
    one_error_line(result, "no pretrained corridor-planner agent found there")
    assert not (tmp_path / "tips" / "P" / "CURRENT").exists()


def test_killed_mid_episode_the_planners_evidence_is_intact_and_the_lift_resumes(tmp_path):
    log = tmp_path / "steps.jsonl"
    command = [sys.executable, "-m", "nanofab_cli", "lift", "--tip", "K", "--agent-kind", "corridor-planner",
               "--profiles", str(tmp_path), "--seed", "4", "--turn", "150", "--log", str(log)]
    kill_mid_episode(command, log, 3)
    store = TipStore.for_tip(tmp_path, "K")
    saved = store.load()
    done = len(saved.episodes)
    assert done >= 2
    state = saved.agent_state
    assert int(state["episodes"][0]) == done
    # one evidence row per saved episode, each as long as its episode
    assert (state["outcome"][0] != 0).sum(dim=1).tolist() == [e["steps"] for e in saved.episodes]
    result = nanofab("lift", "--tip", "K", "--profiles", str(tmp_path), "--seed", "4", "--turn", "150",
                     "--max-episodes", str(done + 2))
    assert f"resuming experiment 1 at episode {done + 1}" in result.stdout, result.stdout
    after = store.load()
    assert after.episodes[:done] == saved.episodes
    assert (after.agent_state["outcome"][0] != 0).sum(dim=1).tolist() == [e["steps"] for e in after.episodes]


def test_a_tip_saved_before_a_setting_existed_is_told_which_defaults_it_goes_on_with(tmp_path):
    first = nanofab("lift", "--tip", "O", "--agent-kind", "corridor-planner", "--profiles", str(tmp_path),
                    "--seed", "2", "--max-episodes", "1")
    assert first.returncode in (0, 1), first.stderr
    meta = TipStore.for_tip(tmp_path, "O").current_generation() / "meta.yaml"
    lines = meta.read_text().splitlines(keepends=True)
    meta.write_text("".join(line for line in lines if not line.strip().startswith("band_radius:")))
    again = nanofab("lift", "--tip", "O", "--profiles", str(tmp_path), "--seed", "2", "--max-episodes", "1")
    assert again.returncode in (0, 1), again.stderr
    assert ("tip O: its corridor-planner agent was saved before these settings existed; it goes on with their "
            f"defaults: band_radius = {PlannerConfig().band_radius:g}") in again.stdout
    # once it has saved an episode its profile records every setting, and the line is not repeated
    third = nanofab("lift", "--tip", "O", "--profiles", str(tmp_path), "--seed", "2", "--max-episodes", "1")
    assert "saved before these settings existed" not in third.stdout
