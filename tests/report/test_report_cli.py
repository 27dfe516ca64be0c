"""`nanofab report` on hand-made results files: tables, JSON, figures, and one clear line on bad input."""

import json
import os

import numpy as np
import pytest
from matplotlib.image import imread

from nanofab_cli.report import build
from nanofab_cli.benchmark.results import SCHEMA, episode_statistics
from tests.cli.helpers import run_in_process

SUCCESS_STEPS = 140


def path(steps, direction):
    """Positions (Å) of an episode of `steps` steps: up 0.1 Å each, and 0.3 Å along direction every other step."""
    p = [[0.0, 0.0, 0.0]]
    for k in range(1, steps + 1):
        x, y, _ = p[-1]
        if k % 2 == 0:
            x, y = x + 0.3 * direction[0], y + 0.3 * direction[1]
        p.append([round(x, 4), round(y, 4), round(0.1 * k, 4)])
    return p


def run_record(run, rupture_steps, n, direction=(-1, -1)):
    """A run whose episodes rupture after the given numbers of steps, then succeed at episode n (if given)."""
    lengths = list(rupture_steps) + ([SUCCESS_STEPS] if n else [])
    ruptured = [path(steps, (1, 0) if k % 2 else (0, -1)) for k, steps in enumerate(rupture_steps)]
    episodes = ruptured + ([path(SUCCESS_STEPS, direction)] if n else [])
    return {
        "run": run,
        "n": n,
        "episode_lengths": lengths,
        "ruptures": [e[-1] for e in ruptured],
        "rupture_episodes": list(range(1, len(ruptured) + 1)),
        "success_trajectory": episodes[-1] if n else None,
    }, episodes


def variant(name, runs, snapshot_episodes=()):
    records = [r for r, _ in runs]
    showcase = {"run": 0, "trajectories": runs[0][1], "snapshots": []}
    if snapshot_episodes:
        import torch

        from nanofab_cli.agent import network

        params = network.init_params(len(snapshot_episodes), torch.Generator().manual_seed(0))
        showcase["snapshots"] = [{"episode": k, "params": params[i].tolist()} for i, k in enumerate(snapshot_episodes)]
    return {"variant": name, "wall_time_s": 1.0, "statistics": episode_statistics([r["n"] for r in records]),
            "runs": records, "showcase": showcase}


@pytest.fixture(scope="module")
def results_file(tmp_path_factory):
    max_episodes = 6
    both = [run_record(0, [12, 25], 3), run_record(1, [20], 2, (-1, 0)), run_record(2, [5, 8, 21, 96, 100, 30], None)]
    baseline = [run_record(0, [15, 22, 18, 9, 100, 95], None), run_record(1, [18, 11, 30, 20], 5, (1, 1))]
    document = {
        "schema": SCHEMA,
        "settings": {"runs": 3, "agent": "all", "trajectory": None, "tip_strength": 1.0,
                     "max_episodes": max_episodes, "seed": 0},
        "versions": {},
        "wall_time_s": 2.0,
        # deliberately not in the paper's order
        "variants": [variant("baseline", baseline), variant("both", both, snapshot_episodes=(1, 2))],
    }
    path_ = tmp_path_factory.mktemp("results") / "r.json"
    path_.write_text(json.dumps(document))
    return path_


def test_table_lists_variants_in_the_papers_order_with_their_counts(results_file, capsys):
    code, out, err = run_in_process(capsys, "report", str(results_file))
    assert code == 0, err
    both, baseline = out.index("both"), out.index("baseline")
    assert both < baseline
    both_row = next(line for line in out.splitlines() if "both" in line)
    # both: 3 experiments, 2 successes (n = 3 and 2), 1 failure, median 2.5 [2.2-2.8]
    assert [c.strip() for c in both_row.strip("│ ").split("│")][1:] == ["3", "2", "1 (33 %)", "2.5 [2.2-2.8]"]


def test_json_holds_the_statistics_of_every_variant(results_file, capsys):
    code, out, err = run_in_process(capsys, "report", str(results_file), "--format", "json")
    assert code == 0, err
    document = json.loads(out)
    groups = {g["name"]: g for g in document["groups"]}
    assert [g["name"] for g in document["groups"]] == ["both", "baseline"]
    assert groups["both"]["successes"] == 2 and groups["both"]["agent_failures"] == 1
    assert groups["baseline"]["median"] == 5.0 and groups["baseline"]["episodes_performed"] == [6, 5]
    rp = groups["baseline"]["rupture_probability"]
    assert sum(rp["ruptures"]) == 6 + 4
    assert rp["episodes_reached"][0] == 6 + 5
    # z = 10 Å and above: the rupture after 100 steps and the success (140 steps); 95 steps rupture just below
    assert rp["episodes_reached"][20] == 2 and rp["ruptures"][19] == 1 and rp["ruptures"][20] == 1
    # Success of "both" run 0 goes along (-1, -1), 0.3 Å every other step: z = 2 Å after 20 steps, 10 lateral steps
    crossings = groups["both"]["crossings_z2"]["points"]
    assert [-3.0, -3.0] in crossings and [-3.0, 0.0] in crossings
    assert groups["both"]["early_ruptures"]["quadrant_percent"] is not None
    assert document["value_function_showcase"] == {"group": "both", "experiment": "run 0", "snapshot_episodes": [1, 2]}
    assert document["figures"] == []


def test_out_writes_the_figures_and_prints_their_paths(results_file, tmp_path, capsys):
    out_dir = tmp_path / "figs" / "new"
    code, out, err = run_in_process(capsys, "report", str(results_file), "--out", str(out_dir))
    assert code == 0, err
    names = sorted(p.name for p in out_dir.iterdir())
    # every figure but the corridor planner's: the file's agents are Q-agents, whose snapshots Fig. 2C draws
    assert names == sorted(v for k, v in build.FIGURE_NAMES.items() if k != "hold_probability")
    for name in names:
        assert str(out_dir / name) in out
        image = imread(out_dir / name)
        assert image.shape[0] > 400 and image.shape[1] > 600


def test_json_with_out_stays_valid_json_and_lists_the_figures(results_file, tmp_path, capsys, monkeypatch):
    drawn = [tmp_path / name for name in build.FIGURE_NAMES.values()]
    monkeypatch.setattr(build, "write_figures", lambda stats, out_dir: drawn)  # drawing is tested above
    code, out, err = run_in_process(capsys, "report", str(results_file), "--format", "json", "--out", str(tmp_path))
    assert code == 0, err
    assert json.loads(out)["figures"] == [str(p) for p in drawn]


def _one_error_line(code, out, err, *words):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nanofab: error: ")
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0]


def test_missing_file_is_one_line_and_exit_2(tmp_path, capsys):
    _one_error_line(*run_in_process(capsys, "report", str(tmp_path / "nope.json")), "nope.json")


def test_a_file_that_is_not_a_results_file_is_refused(tmp_path, capsys):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"schema": "something/1"}))
    _one_error_line(*run_in_process(capsys, "report", str(other)), "other.json", "schema")
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json")
    _one_error_line(*run_in_process(capsys, "report", str(garbage)), "garbage.json")


def test_a_results_file_with_missing_fields_is_refused(tmp_path, capsys):
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"schema": SCHEMA, "settings": {}, "variants": [{"variant": "both", "runs": [{"run": 0}]}]}))
    _one_error_line(*run_in_process(capsys, "report", str(broken)), "broken.json", "episode_lengths")


def test_an_unwritable_out_is_refused_before_any_work(results_file, tmp_path, capsys):
    a_file = tmp_path / "taken"
    a_file.write_text("")
    _one_error_line(*run_in_process(capsys, "report", str(results_file), "--out", str(a_file)), "taken")
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        _one_error_line(*run_in_process(capsys, "report", str(results_file), "--out", str(locked / "figs")), "locked")


def test_tips_without_profiles_are_refused_with_one_clear_line(results_file, capsys, tmp_path):
    _one_error_line(*run_in_process(capsys, "report", "--tip", "D", "--profiles", str(tmp_path)), "no such tip 'D'")
    _one_error_line(*run_in_process(capsys, "report", "--tips", "D", "E", "F", "--profiles", str(tmp_path)), "no such tip 'D'")


def test_sources_must_be_one_results_file_or_tips(results_file, capsys):
    _one_error_line(*run_in_process(capsys, "report", str(results_file), "--tip", "D"), "not both")
    _one_error_line(*run_in_process(capsys, "report", "--tips"), "names of the tips")
    _one_error_line(*run_in_process(capsys, "report", str(results_file), str(results_file)), "one results file")
    _one_error_line(*run_in_process(capsys, "report"), "nothing to report")


def test_tables_and_json_do_not_load_matplotlib(results_file):
    import subprocess
    import sys

    code = (
        "import sys; from nanofab_cli.report import build\n"
        f"build.run([{str(results_file)!r}])\n"
        "print('matplotlib' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


def test_rupture_heights_from_the_file_match_the_episode_lengths(results_file):
    stats = build.load(results_file)
    both = stats.groups[0]
    # every rupture is at the end of its episode: z = 0.1 * steps
    z = np.sort(both.early_ruptures[:, 2])
    assert z.tolist() == pytest.approx(sorted(0.1 * s for s in [12, 25, 20, 5, 8, 21, 96, 100, 30]))


# -- the agent's figure is chosen by its kind -------------------------------------------------------------


def _results_with_kind(tmp_path, name, **fields):
    """A results file of one variant `name` with value snapshots, its variant object updated with `fields`."""
    runs = [run_record(0, [12, 25], 3), run_record(1, [20], 2, (-1, 0))]
    document = {"schema": SCHEMA, "settings": {"runs": 2, "agent": name, "max_episodes": 6, "seed": 0},
                "versions": {}, "variants": [{**variant(name, runs, snapshot_episodes=(1, 2)), **fields}]}
    path_ = tmp_path / f"{name}.json"
    path_.write_text(json.dumps(document))
    return path_


def test_a_variant_that_names_no_kind_is_drawn_as_the_q_agents(tmp_path, capsys):
    results = _results_with_kind(tmp_path, "my-own-agent")  # a variant of no registered kind, as files were
    code, out, err = run_in_process(capsys, "report", str(results), "--out", str(tmp_path / "figs"))
    assert code == 0, err
    assert (tmp_path / "figs" / build.FIGURE_NAMES["value_function"]).exists()


def test_a_kind_without_a_figure_gives_a_note_and_the_other_figures(tmp_path, capsys):
    results = _results_with_kind(tmp_path, "plan", agent_kind="planner")  # a kind this nanofab does not know
    code, out, err = run_in_process(capsys, "report", str(results), "--out", str(tmp_path / "figs"))
    assert code == 0, err
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == sorted(v for k, v in build.FIGURE_NAMES.items() if k not in build.SNAPSHOT_FIGURES)
    assert "plan: the snapshots of its agent are not drawn: 'planner' is not a kind of agent this nanofab knows" \
        in " ".join(out.split())
    code, out, err = run_in_process(capsys, "report", str(results), "--out", str(tmp_path / "figs"), "--format", "json")
    assert code == 0, err
    assert json.loads(out)["notes"][0].startswith("plan: the snapshots of its agent are not drawn")


def test_a_kind_that_is_not_a_name_is_refused_in_one_line(tmp_path, capsys):
    results = _results_with_kind(tmp_path, "both", agent_kind=["q-network"])
    _one_error_line(*run_in_process(capsys, "report", str(results)), "agent_kind must be the name of a kind")


# -- the plane of the agent's figure is the one its run's paths lay in --------------------------------------


@pytest.mark.parametrize("direction", [(1, -1), (-1, 0), (0, 1)])
def test_the_agents_figure_is_drawn_on_the_plane_its_run_lifted_in(direction):
    """A turned or mirrored tip's paths do not lie in the built-in plane x = y: the figure's plane follows them."""
    from nanofab_cli.report.sources import simulate_groups

    runs = [run_record(0, [12, 25], 3, direction), run_record(1, [20], 2, (-1, -1))]
    document = {"settings": {"max_episodes": 6}, "variants": [variant("both", runs, snapshot_episodes=(1, 2))]}
    _, showcase = simulate_groups(document)
    expected = np.asarray(direction, dtype=float) / np.hypot(*direction)
    # The run's two ruptures went along (1, 0) and (0, -1), 12 and 25 steps; its success 140 steps its own way.
    assert np.degrees(np.arccos(np.clip(np.dot(showcase.direction_xy, expected), -1, 1))) < 8
    # Run 1's success along (-1, -1) is not the showcase's run and does not count.
    assert np.dot(showcase.direction_xy, (-2**-0.5, -2**-0.5)) < 0.98
