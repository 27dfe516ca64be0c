"""The report's table by tip class, on small hand-made results documents (population and single tip)."""

import json

from nanofab_cli.benchmark.results import SCHEMA, episode_statistics
from nanofab_cli.report import build, classes
from nanofab_cli.report.sources import from_results_file
from tests.cli.helpers import run_in_process


def _tip(run, turn=0.0, mirror=False, bend=0.0, steepness=1.0, strength=1.0):
    return {"run": run, "turn_degrees": turn, "mirror": mirror, "bend_degrees": bend, "steepness": steepness,
            "strength": strength, "redraws": 0}


def _run(run, n, episodes=4):
    """A run that ruptured at 1 Å in every episode before its success at n (or in all `episodes`, failed)."""
    lengths = [10] * ((n - 1) if n else episodes) + ([140] if n else [])
    ruptured = len(lengths) - (1 if n else 0)
    return {"run": run, "n": n, "episode_lengths": lengths, "ruptures": [[0.0, 0.0, 1.0]] * ruptured,
            "rupture_episodes": list(range(1, ruptured + 1)), "success_trajectory": None}


def _variant(name, ns):
    runs = [_run(run, n) for run, n in enumerate(ns)]
    return {"variant": name, "wall_time_s": 1.0, "statistics": episode_statistics(ns), "runs": runs,
            "showcase": {"run": 0, "trajectories": [], "snapshots": []}}


TIPS = [
    _tip(0, turn=90.0),                  # turned
    _tip(1, turn=200.0, strength=0.85),  # turned and weak
    _tip(2, mirror=True),                # mirrored
    _tip(3, turn=5.0, strength=1.05),    # plain: below every threshold
    _tip(4, bend=-60.0, steepness=0.8),  # bent and shallow
]
BOTH = [3, None, 5, 7, 9]
BASELINE = [None, 2, None, 4, None]


def _population_document():
    return {"schema": SCHEMA, "settings": {"runs": 5, "max_episodes": 150, "tips": "population", "seed": 2},
            "variants": [_variant("both", BOTH), _variant("baseline", BASELINE)],
            "population": {"ranges": {}, "tips": TIPS}}


def _rows(table):
    return {(row["tip_class"], row["variant"]): row for row in table["rows"]}


def test_each_class_counts_the_runs_whose_tip_is_in_it_and_a_run_may_count_twice():
    table, notes = classes.tip_class_table(_population_document())
    assert notes == [] and table["tips"] == "population" and "overlap" in table["overlap"]
    rows = _rows(table)
    # Classes in table order, each with both variants; steep and strong have no tip, so no row.
    assert [key for key in rows] == [(c, v) for c in ("turned", "mirrored", "bent", "shallow", "weak", "plain")
                                     for v in ("both", "baseline")]
    turned = rows[("turned", "both")]  # runs 0 and 1: n 3 and a failure
    assert (turned["experiments"], turned["successes"], turned["agent_failure_probability"]) == (2, 1, 0.5)
    assert turned["median"] == 3.0 and turned["q1"] == turned["q3"] == 3.0
    assert rows[("weak", "both")]["experiments"] == 1 and rows[("weak", "both")]["successes"] == 0
    assert rows[("weak", "baseline")]["median"] == 2.0  # run 1 counts in turned and in weak
    assert rows[("bent", "both")]["median"] == rows[("shallow", "both")]["median"] == 9.0
    assert rows[("plain", "both")]["median"] == 7.0 and rows[("plain", "baseline")]["median"] == 4.0
    assert rows[("mirrored", "baseline")]["agent_failure_probability"] == 1.0
    assert rows[("mirrored", "baseline")]["median"] is None


def test_the_rows_of_several_runs_give_their_quartiles():
    tips = {run: _tip(run, turn=30.0 * (run + 1)) for run in range(4)}
    (row,) = classes.population_rows(tips, {"both": {0: 10, 1: 20, 2: 30, 3: 40}})
    assert row["tip_class"] == "turned" and (row["q1"], row["median"], row["q3"]) == (17.5, 25.0, 32.5)


def test_a_run_without_a_recorded_tip_is_in_no_class_and_noted():
    document = _population_document()
    document["population"]["tips"] = TIPS[:4]
    table, notes = classes.tip_class_table(document)
    assert len(notes) == 1 and "1 run(s) have no recorded tip" in notes[0] and "run 4" in notes[0]
    assert "bent" not in {row["tip_class"] for row in table["rows"]}


def test_a_single_tip_file_has_one_row_per_variant_naming_the_tips_classes(tmp_path):
    document = {"schema": SCHEMA, "settings": {"runs": 3, "max_episodes": 150, "tip_strength": 0.85,
                                               "turn_degrees": 20.0, "trajectory": None},
                "variants": [_variant("both", [4, None, 6])]}
    path = tmp_path / "single.json"
    path.write_text(json.dumps(document))
    stats = from_results_file(path)
    table = stats.tip_classes
    assert table["tips"] == "single tip" and table["tip"] == "built-in corridor, turned 20°, tip strength 0.85"
    (row,) = table["rows"]
    assert row["tip_class"] == "turned, weak" and row["variant"] == "both"
    assert (row["experiments"], row["successes"], row["median"]) == (3, 2, 5.0)


def test_the_table_is_in_the_reports_json_and_printed(tmp_path, capsys, monkeypatch):
    path = tmp_path / "population.json"
    path.write_text(json.dumps(_population_document()))
    stats, _ = build.run([str(path)])
    document = json.loads(build.as_json(stats))
    assert document["tip_classes"]["thresholds"]["bent"] == "|bend_degrees| >= 30"
    assert _rows(document["tip_classes"])[("turned", "both")]["successes"] == 1
    monkeypatch.setenv("COLUMNS", "200")
    code, out, err = run_in_process(capsys, "report", str(path))
    assert code == 0, err
    assert "By tip class" in out and "shallow" in out and "0.500" in out and "the classes overlap" in out
