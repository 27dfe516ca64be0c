"""simulate with tips that change and drift: seen in a seeded run, recorded with the episodes, of the seed only."""

import pytest

from drivers.simulated.nonstationary import Nonstationarity, TipChanges
from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.benchmark import campaign, shards
from nanofab_cli.benchmark.results import read_results
from nanofab_cli.benchmark.runner import simulate_variant

QUICK = dict(runs=3, tip_strength=1.5, max_episodes=4, seed=3)


def run(settings: campaign.SimulateSettings) -> campaign.SimulationOutcome:
    """The campaign's shard tasks computed in this process (no worker processes to start: a faster test)."""
    tasks = campaign.shard_tasks(settings, campaign.simulated_tip(settings))
    parts = shards.InProcess().run(tasks, lambda number, progress: None)
    return campaign.SimulationOutcome(settings, [shards.merge(settings.agent, parts)])


def runs_of(outcome):
    return [(r.run, r.n, r.episode_lengths, r.ruptures, r.tip_changes) for r in outcome.results[0].runs]


def test_tip_changes_are_recorded_with_their_episode_and_change_what_the_runs_meet(tmp_path):
    still = run(campaign.SimulateSettings(**QUICK))
    changing = run(campaign.SimulateSettings(**QUICK, tip_changes=0.5))
    changes = [r.tip_changes for r in changing.results[0].runs]
    assert all(isinstance(c, list) for c in changes) and sum(map(len, changes)) > 0
    for record in changing.results[0].runs:
        assert all(2 <= c["episode"] <= len(record.episode_lengths) for c in record.tip_changes)
    assert [r.tip_changes for r in still.results[0].runs] == [None] * 3
    assert runs_of(still) != runs_of(changing)
    document = changing.document()
    assert document["nonstationarity"]["tip_changes"]["probability"] == 0.5
    assert document["settings"]["tip_changes"] == 0.5
    changing.save(tmp_path / "r.json")
    assert read_results(tmp_path / "r.json")["variants"][0]["runs"][0]["tip_changes"] == changes[0]  # it reads back


def test_drift_alone_changes_the_runs_and_records_no_tip_changes():
    drifting = run(campaign.SimulateSettings(**QUICK, drift=0.02))
    still = run(campaign.SimulateSettings(**QUICK))
    assert runs_of(drifting) != runs_of(still)
    assert all(r.tip_changes == [] for r in drifting.results[0].runs)
    assert drifting.document()["nonstationarity"]["drift"]["angstrom_per_step"] == 0.02


def test_what_happens_to_a_runs_tip_does_not_depend_on_the_shards():
    one = campaign.SimulateSettings(**QUICK, tip_changes=0.5, drift=0.01, shards=1)
    two = campaign.SimulateSettings(**QUICK, tip_changes=0.5, drift=0.01, shards=2)
    first, second = run(one), run(two)
    # The agents' streams are the shards' (so n may differ); the tips' are the runs': where the histories
    # overlap (the same episodes), the same changes at the same episodes.
    for a, b in zip(first.results[0].runs, second.results[0].runs):
        common = min(len(a.episode_lengths), len(b.episode_lengths))
        assert [c for c in a.tip_changes if c["episode"] <= common] == [c for c in b.tip_changes if c["episode"] <= common]
    again = run(two)
    assert runs_of(again) == runs_of(second)  # a seed gives the same run


def test_a_run_that_leaves_the_batch_keeps_its_record_of_changes():
    tips = TipBatch.changing([SimulatedTip(strength=2.5)] * 3, [0, 1, 2], Nonstationarity(TipChanges(1.0), seed=1))
    result = simulate_variant("both", tips, max_episodes=5, seed=2)
    for record in result.runs:
        episodes = len(record.episode_lengths)
        assert [c["episode"] for c in record.tip_changes] == list(range(2, episodes + 1))


@pytest.mark.parametrize("field, value, fragment", [("tip_changes", 1.2, "--tip-changes"), ("drift", 0.5, "--drift"),
                                                     ("tip_changes", float("nan"), "--tip-changes")])
def test_settings_out_of_bounds_are_refused_naming_the_option(field, value, fragment):
    with pytest.raises(ValueError, match=fragment):
        campaign.SimulateSettings(**{field: value})
