"""Damaged results files: the report's loader accepts them or raises ReportError, the one error the CLI turns into a line.

The documents are mutations of real ones: one written by a tiny `simulate` run (through the same
job the command runs), one hand-made with successes, ruptures and value snapshots. Whatever the
loader accepts must also give strict JSON and a table.
"""

import copy
import io
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rich.console import Console

from nanofab_cli.cli import main
from nanofab_cli.cli.console import report_table
from nanofab_cli.report import build
from nanofab_cli.report.groups import ReportError
from nanofab_cli.report.sources import from_results_file
from tests.cli.helpers import nanofab, one_error_line
from tests.report.test_report_cli import run_record, variant


@pytest.fixture(scope="module")
def documents():
    from nanofab_cli.benchmark import campaign as simulation

    settings_ = simulation.SimulateSettings(runs=2, max_episodes=3, tip_strength=2.5, shards=1)
    simulated = simulation.run(settings_, simulation.simulated_tip(settings_)).document()
    hand_made = {
        "schema": simulated["schema"],
        "settings": {"runs": 2, "agent": "both", "max_episodes": 6, "seed": 0},
        "variants": [variant("both", [run_record(0, [12, 25], 3), run_record(1, [20, 5, 8, 21, 96, 30], None)],
                             snapshot_episodes=(1, 2))],
    }
    population = simulation.SimulateSettings(runs=2, max_episodes=2, shards=1, tips="population")
    drawn = simulation.run(population, simulation.campaign_tips(population)).document()
    return [simulated, hand_made, drawn]


HOSTILE = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**30), 10**30), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["", "[/]x", "[bold]", "\x1b[31m", "x" * 300, "nanofab.simulate/1", "both"]),
    st.just([]), st.just({}), st.just([[[[]]]]), st.just([1e308, -1e308, 0.0]), st.just([0.0, 0.0]),
    st.lists(st.integers(-3, 200), max_size=4), st.dictionaries(st.sampled_from(["run", "n", "x"]), st.integers(), max_size=2),
)


def mutate(data, document):
    """The document with one value replaced, a key deleted or an item appended, somewhere down a random path."""
    document = copy.deepcopy(document)
    parent, key, node = None, None, document
    for _ in range(data.draw(st.integers(0, 8), label="depth")):
        if isinstance(node, dict) and node:
            step = data.draw(st.sampled_from(sorted(node)), label="key")
        elif isinstance(node, list) and node:
            step = data.draw(st.integers(0, len(node) - 1), label="index")
        else:
            break
        parent, key, node = node, step, node[step]
    action = data.draw(st.sampled_from(["replace", "delete", "append"]), label="action")
    if action == "append" and isinstance(node, list):
        node.append(data.draw(HOSTILE) if data.draw(st.booleans()) or not node else copy.deepcopy(node[0]))
    elif action == "delete" and parent is not None:
        del parent[key]
    elif parent is not None:
        parent[key] = data.draw(HOSTILE, label="value")
    else:
        document = data.draw(HOSTILE, label="document")
    return document


def strict_json(text):
    def refuse(constant):
        raise AssertionError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


@settings(max_examples=150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_a_damaged_results_file_is_read_or_refused_with_a_report_error(documents, tmp_path, data):
    document = data.draw(st.sampled_from(documents), label="original")
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        document = mutate(data, document)
    path = tmp_path / "r.json"
    path.write_text(json.dumps(document))  # NaN and Infinity as Python writes them
    try:
        stats = from_results_file(path)
    except ReportError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        return
    strict_json(build.as_json(stats))
    Console(file=io.StringIO(), width=120).print(report_table(build.table_rows(stats), title=stats.source))


def test_the_real_documents_themselves_are_read(documents, tmp_path):
    for document in documents:
        path = tmp_path / "r.json"
        path.write_text(json.dumps(document))
        assert from_results_file(path).groups


@pytest.mark.parametrize("bounded_target", [None, True, False])
def test_a_target_given_or_left_to_each_variant_is_read(documents, tmp_path, bounded_target):
    document = copy.deepcopy(documents[1])
    document["settings"]["bounded_target"] = bounded_target  # null: simulate was given neither target flag
    path = tmp_path / "r.json"
    path.write_text(json.dumps(document))
    assert from_results_file(path).groups


def test_the_agent_options_a_results_file_records_are_read(documents, tmp_path):
    document = copy.deepcopy(documents[1])
    document["settings"]["agent_options"] = {"particles": 64, "edge": 0.2, "flag": True}
    path = tmp_path / "r.json"
    path.write_text(json.dumps(document))
    assert from_results_file(path).groups


@pytest.mark.parametrize(
    "change, fragments",
    [
        (lambda d: d["variants"][0]["runs"][0].__setitem__("episode_lengths", "oops"),
         ["variants[0].runs[0].episode_lengths", "must be a list"]),
        (lambda d: d["variants"][0]["runs"][1]["ruptures"][0].__setitem__(2, math.nan),
         ["variants[0].runs[1].ruptures[0]", "finite"]),
        (lambda d: d["variants"][0]["runs"][1]["ruptures"][0].__setitem__(0, 1e308),
         ["variants[0].runs[1].ruptures[0]", "within"]),
        (lambda d: d["variants"][0]["runs"][0].pop("n"), ["variants[0].runs[0]", "missing field 'n'"]),
        (lambda d: d["variants"][0]["runs"][0].__setitem__("n", True), ["variants[0].runs[0].n", "whole number"]),
        (lambda d: d["variants"][0]["showcase"]["snapshots"][0].__setitem__("params", [1.0, 2.0]),
         ["variants[0].showcase.snapshots", "different sizes"]),
        (lambda d: d.__setitem__("settings", {"max_episodes": "150"}), ["settings.max_episodes", "whole number"]),
        (lambda d: d.__setitem__("settings", {"tip_strength": math.inf}), ["settings.tip_strength", "finite"]),
        (lambda d: d.__setitem__("settings", {"steepness": 0}), ["settings.steepness", "positive"]),
        (lambda d: d.__setitem__("settings", {"turn_degrees": 1e6}), ["settings.turn_degrees", "within"]),
        (lambda d: d.__setitem__("settings", {"mirror": "yes"}), ["settings.mirror", "true or false"]),
        (lambda d: d.__setitem__("settings", {"bounded_target": "no"}), ["settings.bounded_target", "true or false"]),
        (lambda d: d.__setitem__("settings", {"agent_options": ["particles", 64]}), ["settings.agent_options"]),
        (lambda d: d.__setitem__("settings", {"agent_options": {"edge": "big"}}),
         ["settings.agent_options.edge", "true, false or a finite number"]),
        (lambda d: d.__setitem__("settings", {"agent_options": {"edge": None}}),
         ["settings.agent_options.edge", "true, false or a finite number"]),
        (lambda d: d.__setitem__("settings", {"agent_options": {f"x{i}": 1 for i in range(65)}}),
         ["settings.agent_options", "more than 64"]),
        (lambda d: d.__setitem__("population", {"ranges": {}}), ["population", "missing field 'tips'"]),
        (lambda d: d.__setitem__("population", {"tips": [{"run": 0}]}), ["population.tips[0]", "missing fields"]),
        (lambda d: d.__setitem__("population", {"tips": [{"run": 0, "turn_degrees": 0, "mirror": False,
                                                          "bend_degrees": 0, "steepness": 1, "strength": 1,
                                                          "redraws": -1}]}),
         ["population.tips[0].redraws", "from 0 to"]),
    ],
)
def test_a_damaged_field_is_named_in_one_line(documents, tmp_path, capsys, change, fragments):
    document = copy.deepcopy(documents[1])
    change(document)
    path = tmp_path / "damaged.json"
    path.write_text(json.dumps(document))
    with pytest.raises(SystemExit) as exit_:
        main(["report", str(path)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"nanofab: error: {path}: "), err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


HOSTILE_NAMES = ["[/]bad", "[bold]loud", "\x1b[31mred", "\x1b]0;title\x07"]


def test_variant_names_are_printed_as_text(documents, tmp_path):
    document = copy.deepcopy(documents[1])
    for name in HOSTILE_NAMES:
        document["variants"].append({**copy.deepcopy(document["variants"][0]), "variant": name})
    path = tmp_path / "names.json"
    path.write_text(json.dumps(document))
    result = nanofab("report", str(path))
    assert result.returncode == 0, result.stderr
    assert "\x1b" not in result.stdout and "\x07" not in result.stdout
    for shown in ("[/]bad", "[bold]loud", "\\x1b[31mred", "\\x1b]0;title\\x07"):
        assert shown in result.stdout, (shown, result.stdout)
    names = [g["name"] for g in strict_json(nanofab("report", str(path), "--format", "json").stdout)["groups"]]
    assert names[1:] == HOSTILE_NAMES  # the JSON keeps the names as they are


def test_a_file_nested_100000_deep_is_one_line(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text('{"schema": "nanofab.simulate/1", "variants": ' + "[" * 100_000 + "]" * 100_000 + "}")
    one_error_line(nanofab("report", str(path)), str(path), "nested too deeply")
    shallow = tmp_path / "nested.json"
    shallow.write_text('{"schema": "nanofab.simulate/1", "settings": {"x": ' + "[" * 500 + "]" * 500 + '}, "variants": []}')
    one_error_line(nanofab("report", str(shallow)), str(shallow), "nested more than")


def test_a_huge_results_file_is_refused_before_it_is_read(tmp_path, monkeypatch, capsys):
    from nanofab_cli.benchmark import results

    monkeypatch.setattr(results, "MAX_RESULTS_BYTES", 1000)
    path = tmp_path / "huge.json"
    path.write_text(" " * 1001)
    with pytest.raises(SystemExit):
        main(["report", str(path)])
    assert "more than a results file may be" in capsys.readouterr().err
