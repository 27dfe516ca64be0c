"""Every renderer prints text from users, files and instruments as text: never as markup, never raw escapes."""

import io
from types import SimpleNamespace

import pytest
from rich.console import Console

from nanofab_cli.cli import console as ui
from nanofab_cli.episode.detection import Calibration

HOSTILE = ["[/]x", "[bold]", "\x1b[31m", "\x1b]0;title\x07", "\x9b2J", "line\nbreak", "bad \udcff byte"]
SHOWN = ["[/]x", "[bold]", "\\x1b[31m", "\\x1b]0;title\\x07", "\\x9b2J", "line\\nbreak", "bad \\udcff byte"]
STATS = {"runs": 3, "experiments": 3, "successes": 2, "agent_failures": 1, "agent_failure_probability": 1 / 3,
         "median": 2.5, "q1": 2.2, "q3": 2.8, "min": 2, "max": 3}


def rendered(renderable) -> str:
    out = io.StringIO()
    Console(file=out, width=400, color_system=None).print(renderable)
    return out.getvalue()


def assert_safe(text: str, *shown: str) -> None:
    for raw in ("\x1b", "\x07", "\x9b", "\udcff"):
        assert raw not in text, (raw, text)
    for s in shown:
        assert s in text, (s, text)


@pytest.mark.parametrize("value, shown", list(zip(HOSTILE, SHOWN)))
def test_plain_shows_control_characters_as_escapes_and_leaves_brackets(value, shown):
    assert ui.plain(value) == shown
    assert ui.plain("tab\tkept é ✓") == "tab\tkept é ✓"


@pytest.mark.parametrize("value, shown", list(zip(HOSTILE, SHOWN)))
def test_every_table_prints_user_and_file_text_as_text(value, shown):
    assert_safe(rendered(ui.variant_table([(value, STATS, 1.0)], title=f"runs of {value}")), shown)
    assert_safe(rendered(ui.report_table([(value, STATS)], title=f"Episodes to success, {value}", group_label=value)),
                shown)
    assert_safe(rendered(ui.confirmation_table({value: {"confirmed": 1}})), shown)
    summary = SimpleNamespace(tip=value, experiment=1, outcome="stopped", episodes=0, reason=value, episode_records=[])
    assert_safe(rendered(ui.lift_summary_table(summary)), shown)
    report = SimpleNamespace(calibration=Calibration(baseline_current_amps=1e-9, noise_fraction=0.01, measured_at=value),
                             readback_error_angstrom=0.0, readings=200, description=value)
    assert_safe(rendered(ui.calibration_table(value, report)), shown)
    memory = SimpleNamespace(experiments=[{"number": 1, "state": "success", "n": 3, "started": value, "ended": value,
                                           "confirmation": {"vacancy": True, "tip_changed": False, "note": value}}])
    assert_safe(rendered(ui.experiments_table(value, memory)), shown)


def test_the_live_view_and_its_messages_print_text_as_text(monkeypatch):
    out = io.StringIO()
    monkeypatch.setattr(ui, "console", Console(file=out, width=400, color_system=None))
    display = ui.LiftDisplay("[/]x", 150, live=False)
    display.update(SimpleNamespace(state=SimpleNamespace(value="episode"), kind="message",
                                   data={"text": "instrument said \x1b[2J[/]"}))
    ui.console.print(display._render())
    assert_safe(out.getvalue(), "[/]x", "instrument said \\x1b[2J[/]")


def test_say_and_fail_print_one_line_of_text(monkeypatch, capsys):
    out = io.StringIO()
    monkeypatch.setattr(ui, "console", Console(file=out, width=40, color_system=None))
    ui.say("written to /a/[/]b/\x1b]0;t\x07/" + "long" * 20)
    assert out.getvalue().count("\n") == 1  # not wrapped: a path stays one line to copy
    assert_safe(out.getvalue(), "[/]b/\\x1b]0;t\\x07/")
    with pytest.raises(SystemExit) as exit_:
        ui.fail("bad [/]x\nsecond \x1b[31mline")
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("nanofab: error: bad [/]x; second \\x1b[31mline")


def test_a_failure_of_several_problems_is_one_line_of_them_all(capsys):
    with pytest.raises(SystemExit) as exit_info:
        ui.fail("station.yaml: axes.x.min_volts: missing\nstation.yaml: axes.y.channel: missing\n", code=2)
    assert exit_info.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert lines == ["nanofab: error: station.yaml: axes.x.min_volts: missing; station.yaml: axes.y.channel: missing"]
