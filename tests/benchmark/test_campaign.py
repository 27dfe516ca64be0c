"""The simulate job: runs split into shards, computed in parallel or not, with the same results."""

import json
from pathlib import Path

import pytest
import torch

from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import Agent, AgentConfig
from nanofab_cli.benchmark import campaign
from nanofab_cli.benchmark import shards as shards_module
from nanofab_cli.benchmark.pretrained import FirstSuccess
from nanofab_cli.benchmark.runner import simulate_variant

QUICK = dict(tip_strength=2.5, max_episodes=5)


def records(outcome):
    return [[(r.run, r.n, r.episode_lengths, r.ruptures) for r in v.runs] for v in outcome.results]


def test_every_run_is_in_exactly_one_shard():
    settings = campaign.SimulateSettings(runs=7, agent="all", shards=3)
    shards = campaign.shards_of(settings)
    assert len(shards) == 4 * 3
    for variant in settings.variants:
        ids = sorted(i for s in shards if s.variant == variant for i in s.run_ids(7))
        assert ids == list(range(7))
    assert len({s.seed(0) for s in shards if s.variant == "both"}) == 3  # each shard its own random stream
    assert campaign.shards_of(campaign.SimulateSettings(runs=1, shards=4)) == [campaign.Shard("both", 0, 1)]


def test_results_do_not_depend_on_the_cores_that_computed_them(monkeypatch):
    settings = campaign.SimulateSettings(runs=4, seed=5, **QUICK)
    tip = campaign.simulated_tip(settings)
    parallel = campaign.run(settings, tip)
    monkeypatch.setattr(campaign.os, "cpu_count", lambda: 1)
    sequential = campaign.run(settings, tip)
    assert records(parallel) == records(sequential)
    assert [r.run for r in parallel.results[0].runs] == [0, 1, 2, 3]
    assert parallel.results[0].showcase.run == 0


def test_one_shard_is_the_plain_batched_run_with_the_users_seed():
    settings = campaign.SimulateSettings(runs=3, seed=2, shards=1, **QUICK)
    tip = campaign.simulated_tip(settings)
    direct = simulate_variant("both", TipBatch.of(SimulatedTip(strength=2.5), 3), max_episodes=5, seed=2)
    assert records(campaign.run(settings, tip))[0] == [(r.run, r.n, r.episode_lengths, r.ruptures) for r in direct.runs]


def test_the_kept_pretrained_agent_is_the_earliest_success_whatever_order_shards_report_in():
    def agent_after(episodes):
        agent = Agent(AgentConfig(), 1)
        agent.episodes = torch.tensor([episodes])
        return agent

    keeper = FirstSuccess()
    keeper(4, agent_after(9))
    keeper(1, agent_after(3))
    keeper(0, agent_after(3))
    keeper(2, agent_after(5))
    assert keeper.run == 0 and int(keeper.agent.episodes[0]) == 3


def test_paper_target_setting_reaches_every_shards_agents(monkeypatch):
    seen = []

    def recording(*args, agent_options=None, **kwargs):
        seen.append(agent_options.get("bounded_target", "not given"))
        return simulate_variant(*args, agent_options=agent_options, **kwargs)

    monkeypatch.setattr(shards_module, "simulate_variant", recording)
    monkeypatch.setattr(campaign.os, "cpu_count", lambda: 1)  # in this process, where the recorder is
    for bounded in (False, True, None):
        settings = campaign.SimulateSettings(runs=2, seed=3, shards=2, bounded_target=bounded, **QUICK)
        outcome = campaign.run(settings, campaign.simulated_tip(settings))
        assert outcome.settings.as_dict()["bounded_target"] is bounded
    # None (no --paper-target / --bounded-target): not passed, so each variant keeps its own default
    assert seen == [False, False, True, True, "not given", "not given"]


def test_every_setting_a_kind_takes_is_one_a_simulation_gives_and_its_memory_plan_sees_it(monkeypatch):
    from nanofab_cli.agent import kinds
    from nanofab_cli.benchmark import capacity

    for kind in kinds.KINDS.values():
        assert set(kind.settings) <= set(campaign.AGENT_SETTINGS), kind.name
    settings = campaign.SimulateSettings(runs=3, agent="both", bounded_target=False)
    assert settings.agent_settings() == (("bounded_target", False),)
    # the memory plan gives each kind the same options as its shards do
    seen = []
    real = kinds.AgentKind.bytes_per_run

    def recording(self, variant, max_episodes, options=None):
        seen.append((self.name, dict(options or {})))
        return real(self, variant, max_episodes, options)

    monkeypatch.setattr(kinds.AgentKind, "bytes_per_run", recording)
    capacity.Plan(3, ("both", "plan"), 10, 1, settings.agent_settings()).peak_bytes()
    assert ("q-network", {"bounded_target": False}) in seen and ("corridor-planner", {}) in seen


def test_agent_options_are_typed_once_and_reach_the_shards_agents_and_the_memory_plan(monkeypatch):
    from nanofab_cli.agent import kinds
    from nanofab_cli.benchmark import capacity

    settings = campaign.SimulateSettings(runs=2, agent="plan", agent_options=(("particles", "32"), ("edge", 0.2)))
    assert settings.agent_options == (("particles", 32), ("edge", 0.2))
    assert settings.as_dict()["agent_options"] == {"particles": 32, "edge": 0.2}
    assert "agent_options" not in campaign.SimulateSettings(runs=2, agent="plan").as_dict()  # as before they existed
    assert dict(settings.agent_settings())["particles"] == 32
    more = campaign.SimulateSettings(runs=2, agent="plan", agent_options=(("particles", "20000"),))
    plan = capacity.Plan(2, ("plan",), 150, 1, more.agent_settings())
    assert plan.peak_bytes() > capacity.Plan(2, ("plan",), 150, 1, settings.agent_settings()).peak_bytes()
    made = []
    real = kinds.AgentKind.create

    def recording(self, variant=None, runs=1, seed=0, options=None):
        agent = real(self, variant, runs, seed=seed, options=options)
        made.append(agent.config.particles)
        return agent

    monkeypatch.setattr(kinds.AgentKind, "create", recording)
    monkeypatch.setattr(campaign.os, "cpu_count", lambda: 1)
    quick = campaign.SimulateSettings(runs=2, agent="plan", shards=2, agent_options=(("particles", "32"),), **QUICK)
    campaign.run(quick, campaign.simulated_tip(quick))
    assert made == [32, 32]  # each shard's agent


@pytest.mark.parametrize("options, fragment", [
    ((("edge", "1"), ("edge", "2")), "--agent-option edge is given twice"),
    ((("particles", "1.5"),), "particles takes a whole number"),
    ((("gamma", "0.5"),), "'gamma' is not a setting of the corridor planner"),
    (("particles=3",), "an agent option is a NAME=VALUE pair"),
])
def test_bad_agent_options_are_refused_when_the_settings_are_made(options, fragment):
    with pytest.raises(ValueError, match=fragment.replace("(", r"\(")):
        campaign.SimulateSettings(runs=2, agent="plan", agent_options=options)


def test_agent_options_for_all_four_variants_must_suit_each():
    settings = campaign.SimulateSettings(runs=2, agent="all", agent_options=(("gamma", "0.9"),))
    assert settings.agent_options == (("gamma", 0.9),)
    with pytest.raises(ValueError, match="rupture-avoidance variant has no environment model"):
        campaign.SimulateSettings(runs=2, agent="all", agent_options=(("model_fraction", "0.5"),))


def test_the_results_name_each_variants_agent_kind_and_the_report_draws_its_figure_by_it():
    from nanofab_cli.agent import kinds
    from nanofab_cli.report.sources import simulate_groups

    outcome = campaign.run(campaign.SimulateSettings(runs=2, agent="baseline", **QUICK), SimulatedTip(strength=2.5))
    document = outcome.document()
    assert [v["agent_kind"] for v in document["variants"]] == [kinds.of_variant("baseline").name]
    document["variants"][0]["agent_kind"] = "some-other-kind"
    _, showcase = simulate_groups(document)
    assert showcase.kind == "some-other-kind"  # read from the file, not implied by the variant's name


def test_the_single_tips_transforms_are_its_settings():
    settings = campaign.SimulateSettings(runs=2, turn_degrees=20.0, mirror=True, bend_degrees=-45.0, steepness=1.2,
                                         tip_strength=0.9)
    assert campaign.simulated_tip(settings) == SimulatedTip(strength=0.9, turn_degrees=20.0, mirror=True,
                                                            bend_degrees=-45.0, steepness=1.2)
    assert campaign.campaign_tips(settings) == campaign.simulated_tip(settings)
    assert campaign.simulated_tip(campaign.SimulateSettings()) == SimulatedTip()


@pytest.mark.parametrize("fields, fragment", [
    ({"turn_degrees": 10.0}, "--turn describe the single tip"),
    ({"mirror": True, "tip_strength": 2.0}, "--mirror, --tip-strength describe the single tip"),
    ({"steepness": 1.1}, "--steepness"),
])
def test_the_single_tips_options_are_refused_with_a_population(fields, fragment):
    with pytest.raises(ValueError, match=fragment):
        campaign.SimulateSettings(tips="population", **fields)


def test_a_ranges_file_needs_a_population():
    with pytest.raises(ValueError, match="--tips FILE"):
        campaign.SimulateSettings(tip_ranges=Path("r.yaml"))


def test_a_populations_results_record_every_runs_tip_and_its_refused_draws(tmp_path):
    ranges = tmp_path / "weak.yaml"
    ranges.write_text("strength: [0.1, 0.4]\n")  # many of these cannot be lifted: drawn again
    settings = campaign.SimulateSettings(runs=4, agent="both", max_episodes=2, seed=1, tips="population",
                                         tip_ranges=ranges)
    tips = campaign.campaign_tips(settings)
    outcome = campaign.run(settings, tips)
    document = outcome.document()
    assert document["settings"]["tips"] == "population" and document["settings"]["tip_ranges"] == str(ranges)
    recorded = document["population"]["tips"]
    assert [t["run"] for t in recorded] == [0, 1, 2, 3]
    for t, drawn in zip(recorded, tips.drawn):
        assert t == {"run": t["run"], **drawn.tip.transforms, "strength": drawn.tip.strength, "redraws": drawn.redraws}
        assert 0.1 <= t["strength"] <= 0.4
    assert sum(t["redraws"] for t in recorded) == tips.redraws > 0
    assert document["population"]["ranges"]["strength"] == [0.1, 0.4]
    path = tmp_path / "r.json"
    outcome.save(path)
    from nanofab_cli.benchmark.results import read_results

    assert read_results(path)["population"] == json.loads(json.dumps(document["population"]))


def test_a_single_tips_results_hold_no_population():
    settings = campaign.SimulateSettings(runs=1, agent="both", max_episodes=1, shards=1)
    assert "population" not in campaign.run(settings, campaign.campaign_tips(settings)).document()
