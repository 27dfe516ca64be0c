"""benchmark/pretrained.py, `simulate --pretrain-tips K`: one agent lifts K tips in turn, its memory carried over."""

import time
from functools import lru_cache

import torch
import yaml

from drivers.simulated.tip import SimulatedTip
from nanofab_cli.benchmark import campaign
from nanofab_cli.benchmark.pretrained import pretrain
from nanofab_cli.store import TipStore

STRONG = SimulatedTip(strength=20.0)  # a corridor wider than the lattice's reach: lifted at the first episode
STRONG_MIRRORED = SimulatedTip(strength=20.0, mirror=True)
HOPELESS = SimulatedTip(strength=0.3)  # no agent lifts it in a few episodes
FAST = {"max_train_steps": 100}  # the agents train less between episodes: fast tests of what drives them


def saved_files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_one_agent_lifts_each_tip_in_turn_until_it_succeeds_or_reaches_the_limit_and_moves_on():
    pretraining = pretrain("both", [STRONG, HOPELESS, STRONG_MIRRORED], max_episodes=4, seed=3, agent_options=FAST)
    first, hopeless, last = pretraining.result.runs
    assert [r.run for r in pretraining.result.runs] == [0, 1, 2]
    assert first.n is not None and len(first.episode_lengths) == first.n  # stopped at its first success
    assert hopeless.n is None and len(hopeless.episode_lengths) == 4  # the limit, then the next tip
    assert len(hopeless.ruptures) == 4
    assert last.n is not None and last.success_trajectory is not None
    # One agent, carried: its experience counts every episode of every tip.
    episodes = sum(len(r.episode_lengths) for r in pretraining.result.runs)
    assert pretraining.agent.runs == 1 and int(pretraining.agent.episodes[0]) == episodes
    assert pretraining.successes == 2


def test_each_tip_starts_with_what_the_agent_knew_marked_as_another_tips():
    pretraining = pretrain("both", [HOPELESS, STRONG_MIRRORED], max_episodes=4, seed=3, agent_options=FAST)
    state = pretraining.agent.state_dict()["experience"]
    steps_on_first = sum(pretraining.result.runs[0].episode_lengths)
    assert int(state["inherited"][0]) == steps_on_first  # the first tip's transitions, handed to the second
    assert int(state["size"][0]) == steps_on_first + sum(pretraining.result.runs[1].episode_lengths)


def test_the_carried_agent_is_not_a_fresh_one_on_the_next_tip():
    carried = pretrain("both", [STRONG, HOPELESS], max_episodes=4, seed=3, agent_options=FAST).result.runs[1]
    fresh = pretrain("both", [HOPELESS], max_episodes=4, seed=3, agent_options=FAST).result.runs[0]
    assert carried.episode_lengths != fresh.episode_lengths or carried.ruptures != fresh.ruptures


def test_a_pretraining_is_its_seed_and_leaves_torchs_threads_as_they_were():
    threads = torch.get_num_threads()
    a = pretrain("both", [HOPELESS, STRONG_MIRRORED], max_episodes=4, seed=5, agent_options=FAST)
    b = pretrain("both", [HOPELESS, STRONG_MIRRORED], max_episodes=4, seed=5, agent_options=FAST)
    assert torch.get_num_threads() == threads
    assert [r.episode_lengths for r in a.result.runs] == [r.episode_lengths for r in b.result.runs]
    assert torch.equal(a.agent.state_dict()["params"], b.agent.state_dict()["params"])


def pretraining_settings(**overrides):
    return campaign.SimulateSettings(**{"runs": 2, "seed": 5, "max_episodes": 2, "shards": 1, "tips": "population",
                                        "pretrain_tips": 2, **overrides})


@lru_cache
def population_of(settings):
    return campaign.campaign_tips(settings)  # drawn once for the tests that share it: each tip's search takes a while


def test_the_same_pretraining_writes_the_same_profile_byte_for_byte_with_each_tips_provenance(tmp_path):
    """The regeneration check on a small K (bench/pretrained_regenerates.py runs the shipped command itself)."""
    settings = pretraining_settings(max_episodes=1)
    tips = population_of(settings)
    first, second = tmp_path / "first", tmp_path / "second"
    outcome = campaign.run(settings, tips, save_agent_to=first)
    time.sleep(2.1)  # past a second and zip's 2-second time resolution: a time written would differ
    assert campaign.run(settings, tips, save_agent_to=second).saved_agent
    assert outcome.saved_agent and saved_files(first) == saved_files(second)
    meta = yaml.safe_load((first / "gen-000001" / "meta.yaml").read_text())
    assert meta["schema_version"] == 2 and meta["agent_kind"] == "q-network" and meta["saved"] is None
    experiments = meta["experiments"]
    assert [e["number"] for e in experiments] == [0, 1]
    assert experiments[0]["settings"] == settings.as_dict() and experiments[0]["settings"]["pretrain_tips"] == 2
    records = outcome.results[0].runs
    for experiment, record, drawn in zip(experiments, records, tips.drawn):
        assert experiment["tip"] == drawn.record() and experiment["n"] == record.n
        assert experiment["state"] == ("success" if record.n else "limit")
        assert experiment["episodes"] == len(record.episode_lengths) and experiment["ended"] is None
    memory = TipStore(first, "pretrained").load()
    assert int(memory.agent_state["episodes"][0]) == sum(e["episodes"] for e in experiments)


def test_the_outcome_is_a_results_document_of_one_record_per_tip():
    settings = pretraining_settings(max_episodes=1)
    outcome = campaign.run(settings, population_of(settings))
    document = outcome.document()
    assert outcome.saved_agent is None  # nowhere to save it
    assert [run["run"] for run in document["variants"][0]["runs"]] == [0, 1]
    assert len(document["population"]["tips"]) == 2 and document["settings"]["pretrain_tips"] == 2


def test_settings_refuse_a_pretraining_that_is_not_one_agent_over_a_population():
    import pytest

    for overrides, problem in [({"pretrain_tips": 0, "runs": 1}, "at least 1"),
                               ({"tips": "single"}, "--tips population"),
                               ({"agent": "all"}, "single --agent"),
                               ({"runs": 3}, "--runs 3"),
                               ({"shards": 2}, "--shards")]:
        with pytest.raises(ValueError, match=problem):
            pretraining_settings(**overrides)


def test_with_tip_changes_each_pretraining_tip_changes_as_that_run_of_a_campaign_would():
    from drivers.simulated.nonstationary import Nonstationarity, RunHistory, TipChanges

    model = Nonstationarity(TipChanges(1.0), seed=8)
    pretraining = pretrain("both", [HOPELESS, HOPELESS], max_episodes=3, seed=3, agent_options=FAST,
                           nonstationarity=model)
    for number, record in enumerate(pretraining.result.runs):
        assert [c["episode"] for c in record.tip_changes] == [2, 3]
        alone = RunHistory(HOPELESS, model, number)
        for _ in range(3):
            alone.start_episode()
        assert record.tip_changes == alone.changes  # tip i's stream is run i's
    assert pretrain("both", [HOPELESS], max_episodes=2, seed=3, agent_options=FAST).result.runs[0].tip_changes is None
