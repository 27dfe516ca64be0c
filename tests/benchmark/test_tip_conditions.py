"""bench/tip_conditions.py: its agent options reach the campaign, and bad ones stop it before any run."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parents[2]
_PATH = _ROOT / "bench" / "tip_conditions.py"
_SPEC = importlib.util.spec_from_file_location("tip_conditions", _PATH)
conditions = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(conditions)


def test_agent_options_are_typed_by_the_agents_kind_and_recorded_in_the_results(tmp_path, monkeypatch):
    monkeypatch.setitem(conditions.CONDITIONS, "builtin", dict(runs=2, seed=0, max_episodes=2))
    options = conditions.agent_options(["particles=16", " band_radius = 1.7"])
    assert options == (("particles", "16"), ("band_radius", "1.7"))
    path = conditions.run_condition("builtin", "plan", tmp_path, options)
    document = json.loads(path.read_text())
    assert document["settings"]["agent_options"] == {"particles": 16, "band_radius": 1.7}
    # without options the file says nothing of them, as simulate's does
    (tmp_path / "plain").mkdir()
    plain = conditions.run_condition("builtin", "plan", tmp_path / "plain")
    assert "agent_options" not in json.loads(plain.read_text())["settings"]


@pytest.mark.parametrize("given, words", [
    (["particles"], "is not NAME=VALUE"),
    (["=3"], "is not NAME=VALUE"),
    (["particlez=3"], "'particlez' is not a setting of the corridor planner"),
    (["particles=1.5"], "particles"),
])
def test_a_bad_agent_option_is_one_line_and_runs_nothing(tmp_path, given, words):
    out = tmp_path / "out"
    command = [sys.executable, str(_PATH), "--out", str(out), "--agent", "plan", "--conditions", "builtin"]
    for text in given:
        command += ["--agent-option", text]
    result = subprocess.run(command, capture_output=True, text=True, cwd=_ROOT, timeout=120,
                            env={"PYTHONPATH": str(_ROOT), "PATH": "/usr/bin:/bin"})
    assert result.returncode == 2
    assert words in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists()


def test_an_option_one_of_the_agents_does_not_take_is_refused_before_the_first_campaign(tmp_path):
    with pytest.raises(ValueError, match="'particles' is not a setting of the q-network agents"):
        conditions.settings_of("builtin", "both", conditions.agent_options(["particles=32"]))
