"""The bound of `simulate --runs` by the machine's memory."""

import pytest

from nanofab_cli.agent import VARIANTS, AgentConfig, q_memory
from nanofab_cli.benchmark import campaign, capacity


def plan(runs, **kw):
    return capacity.Plan(runs, kw.pop("variants", ("both",)), kw.pop("max_episodes", 150), kw.pop("shards", 2), **kw)


def test_the_peak_grows_with_runs_episodes_and_variants():
    assert plan(200).peak_bytes() > plan(100).peak_bytes()
    assert plan(100, max_episodes=150).peak_bytes() > plan(100, max_episodes=10).peak_bytes()
    assert plan(100, variants=VARIANTS, shards=1, cores=4).peak_bytes() > plan(100, shards=1, cores=4).peak_bytes()


def test_a_run_is_planned_with_at_least_its_agent_and_its_longest_experience():
    per_run = q_memory.bytes_per_run(AgentConfig(), 150)
    # 150 episodes of at most 140 steps, 40 bytes a transition, and the live + target networks
    assert per_run > 150 * 140 * 40 + 2 * 1236 * 4
    assert per_run < 20 * 2**20  # and not absurdly more (measured: 1.8 MB in a hard case)


def test_the_largest_number_of_runs_is_the_largest_that_fits():
    available = 8 * 2**30
    most = plan(1).largest_runs(available)
    assert plan(most).peak_bytes() <= available < plan(most + 1).peak_bytes()


def test_too_many_runs_are_refused_naming_the_memory_and_the_limit():
    problem = capacity.runs_problem(plan(10**9), available=8 * 2**30)
    most = plan(1).largest_runs(8 * 2**30)
    assert f"--runs {10**9}" in problem and "8 GB are available" in problem and f"at most {most} runs" in problem
    assert capacity.runs_problem(plan(most), available=8 * 2**30) is None


def test_simulate_settings_check_the_memory_only_when_asked(monkeypatch):
    monkeypatch.setattr(capacity, "available_memory_bytes", lambda: 2**30)
    settings = campaign.SimulateSettings(runs=10**6)  # constructing settings does not depend on the machine
    with pytest.raises(ValueError, match="1 GB are available"):
        settings.check_capacity()
    campaign.SimulateSettings(runs=10).check_capacity()


def test_runs_per_shard_are_bounded_by_the_run_tag_of_the_lattice_keys(monkeypatch):
    from nanofab_cli.agent import lattice

    monkeypatch.setattr(capacity, "available_memory_bytes", lambda: 2**50)
    with pytest.raises(ValueError, match="runs per shard"):
        campaign.SimulateSettings(runs=campaign.MAX_RUNS_PER_SHARD + 1, shards=1).check_capacity()
    campaign.SimulateSettings(runs=campaign.MAX_RUNS_PER_SHARD, shards=1).check_capacity()
    import torch

    # the last row still gets its own, non-negative tag; one more would not
    row, _ = lattice.split_key(lattice.key(torch.zeros(1, 3, dtype=torch.long), torch.tensor([campaign.MAX_RUNS_PER_SHARD - 1])))
    assert int(row) == campaign.MAX_RUNS_PER_SHARD - 1
    row, _ = lattice.split_key(lattice.key(torch.zeros(1, 3, dtype=torch.long), torch.tensor([campaign.MAX_RUNS_PER_SHARD])))
    assert int(row) != campaign.MAX_RUNS_PER_SHARD



def test_each_kind_estimates_its_own_runs(monkeypatch):
    from tests.agent import toy_kind

    toy_kind.register(monkeypatch)
    tally, both = plan(1, variants=("tally",)), plan(1)
    assert tally.bytes_per_run("tally") == toy_kind.bytes_per_run("tally", 150)
    assert both.bytes_per_run("both") == q_memory.bytes_per_run(AgentConfig(), 150)
    assert plan(100, variants=("tally",)).peak_bytes() < plan(100).peak_bytes()
