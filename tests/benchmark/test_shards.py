"""Shard tasks: frozen, picklable data whose computation is a pure function of them."""

import pickle

import pytest

from drivers.simulated.tip import SimulatedTip
from nanofab_cli.benchmark import campaign
from nanofab_cli.benchmark.shards import InProcess, Shard, ShardTask, merge, run_shard

BOUNDED = (("bounded_target", True),)
TASK = ShardTask("both", (1, 4, 7), seed=21, max_episodes=4, agent_settings=BOUNDED, tip=SimulatedTip(strength=2.0))


def runs_of(result):
    return [(r.run, r.n, r.episode_lengths, r.ruptures, r.rupture_episodes, r.success_trajectory) for r in result.runs]


def test_the_same_task_gives_the_same_runs_also_after_travelling_as_a_pickle():
    first, again = run_shard(TASK), run_shard(TASK)
    travelled = pickle.loads(pickle.dumps(TASK))
    assert travelled == TASK
    assert runs_of(first) == runs_of(again) == runs_of(run_shard(travelled))
    assert first.showcase == again.showcase


def test_a_shards_records_carry_the_global_run_numbers_and_its_showcase_is_its_first_run():
    result = run_shard(TASK)
    assert [r.run for r in result.runs] == [1, 4, 7]
    assert result.showcase.run == 1 and len(result.showcase.trajectories) == len(result.runs[0].episode_lengths)


def test_a_different_seed_or_tip_is_a_different_task():
    other_seed = ShardTask("both", TASK.runs, 22, TASK.max_episodes, TASK.agent_settings, TASK.tip)
    other_tip = ShardTask("both", TASK.runs, TASK.seed, TASK.max_episodes, TASK.agent_settings, SimulatedTip(strength=2.1))
    assert other_seed != TASK and other_tip != TASK
    assert runs_of(run_shard(other_seed)) != runs_of(run_shard(TASK))


def test_the_settings_become_one_task_per_shard_covering_every_run_once():
    settings = campaign.SimulateSettings(runs=7, agent="all", shards=3, seed=5, max_episodes=9, bounded_target=False)
    tip = SimulatedTip(strength=1.3)
    tasks = campaign.shard_tasks(settings, tip)
    assert [(t.variant, t.seed) for t in tasks] == [(s.variant, s.seed(5)) for s in campaign.shards_of(settings)]
    for variant in settings.variants:
        assert sorted(run for t in tasks if t.variant == variant for run in t.runs) == list(range(7))
    assert all(t.max_episodes == 9 and t.agent_settings == (("bounded_target", False),) and t.tip == tip for t in tasks)
    assert pickle.loads(pickle.dumps(tasks)) == tasks


def test_in_process_hands_out_each_successful_runs_agent_with_its_global_number():
    easy = ShardTask("both", (3, 5), 2, 20, BOUNDED, SimulatedTip(strength=6.0))
    succeeded = []
    (result,) = InProcess(on_success=lambda run, agent: succeeded.append((run, agent.runs))).run(
        [easy], lambda number, p: None)
    assert sorted(succeeded) == sorted((r.run, 1) for r in result.runs if r.n is not None)
    assert len(succeeded) == 2  # a wide corridor: both runs succeed within 20 episodes


def test_merged_shards_are_one_variant_in_run_order_with_the_showcase_of_run_0():
    shards = [Shard("both", i, 2) for i in range(2)]
    parts = [run_shard(ShardTask("both", tuple(s.run_ids(5)), s.seed(0), 3, BOUNDED, SimulatedTip(strength=2.5)))
             for s in reversed(shards)]
    merged = merge("both", parts)
    assert [r.run for r in merged.runs] == [0, 1, 2, 3, 4]
    assert merged.showcase.run == 0
    assert merged.wall_time_s == max(p.wall_time_s for p in parts)


def population_settings(**fields):
    return campaign.SimulateSettings(runs=5, agent="both", max_episodes=2, seed=4, tips="population", **fields)


def test_a_populations_tasks_carry_each_runs_own_tip_whatever_the_shard_count():
    tips_by_shards = []
    for shards in (1, 2, 3):
        settings = population_settings(shards=shards)
        tasks = campaign.shard_tasks(settings, campaign.campaign_tips(settings))
        by_run = {run: tip for task in tasks for run, tip in zip(task.runs, task.tips().tips)}
        tips_by_shards.append([by_run[run] for run in range(5)])
    assert tips_by_shards[0] == tips_by_shards[1] == tips_by_shards[2]
    assert len(set(tips_by_shards[0])) == 5  # every run its own tip


def test_a_task_with_one_tip_per_run_lifts_each_run_with_its_own():
    weak, strong = SimulatedTip(strength=0.5), SimulatedTip(strength=6.0, turn_degrees=90.0)
    task = ShardTask("both", (0, 1), 2, 20, BOUNDED, (weak, strong))
    assert task.tips().tips == (weak, strong)
    assert pickle.loads(pickle.dumps(task)) == task
    (result,) = InProcess().run([task], lambda number, p: None)
    assert result.runs[1].n is not None  # the wide corridor is lifted within 20 episodes


def test_a_task_with_the_wrong_number_of_tips_is_refused():
    task = ShardTask("both", (0, 1, 2), 2, 20, BOUNDED, (SimulatedTip(), SimulatedTip()))
    with pytest.raises(ValueError, match="2 tips for 3 runs"):
        task.tips()


def test_a_kind_is_given_only_the_settings_that_are_its_own(monkeypatch):
    from tests.agent import toy_kind

    toy_kind.register(monkeypatch)
    assert TASK.agent_options() == {"bounded_target": True}
    tally = ShardTask("tally", (0, 1), 3, 2, (("bounded_target", False),), SimulatedTip())
    assert tally.agent_options() == {}
    # and it runs: the tally agent takes no bounded_target, which it would refuse
    assert len(run_shard(tally).runs) == 2
