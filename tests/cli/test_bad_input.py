"""Bad options through the real entry point: one `nanofab: error:` line naming the option, exit 2, never a hang.

Every case runs in a subprocess with a timeout, so that a FIFO or a device that would block the
command fails the test instead of hanging the suite.
"""

import json
import os

import pytest

from tests.cli.helpers import nanofab, one_error_line


@pytest.fixture(scope="module")
def places(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad-input")
    fifo = root / "fifo"
    os.mkfifo(fifo)
    (root / "a-file").write_text("")
    deep = root / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    binary = root / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    huge_int = root / "huge-int.json"
    huge_int.write_text('{"schema": "nanofab.simulate/1", "variants": [], "x": ' + "9" * 100_000 + "}")
    return {"fifo": str(fifo), "root": str(root), "file": str(root / "a-file"), "deep": str(deep),
            "binary": str(binary), "huge_int": str(huge_int), "profiles": str(root / "profiles")}


CASES = [
    # (command line with {placeholders}, fragments of the one line)
    ("lift --tip D --tip-strength nan", ["--tip-strength", "finite positive"]),
    ("lift --tip D --tip-strength inf", ["--tip-strength", "finite positive"]),
    ("simulate --tip-strength nan", ["--tip-strength", "finite positive"]),
    ("simulate --tip-strength inf", ["--tip-strength", "finite positive"]),
    ("lift --tip D --seed -5", ["--seed", "from 0 to"]),
    ("calibrate --tip D --seed -5", ["--seed", "from 0 to"]),
    ("simulate --seed -5", ["--seed", "from 0 to"]),
    ("simulate --seed 9223372036854775808", ["--seed", "2**63 - 1"]),
    ("lift --tip D --log {file}/missing/steps.log", ["--log", "cannot be written"]),
    ("lift --tip D --log /proc/missing/steps.log", ["--log", "cannot be written"]),
    ("lift --tip D --log /dev/full", ["--log", "character device"]),
    ("lift --tip D --log {fifo}", ["--log", "FIFO"]),
    ("lift --tip D --log {root}", ["--log", "directory"]),
    ("lift --tip D --log {file}/steps.log", ["--log", "cannot be written"]),
    ("lift --tip D --max-episodes 100000000", ["--max-episodes", "from 1 to 10000"]),
    ("lift --tip D --trajectory /dev/zero", ["--trajectory", "character device"]),
    ("lift --tip D --station {fifo}", ["--station", "FIFO"]),
    ("calibrate --tip D --station /dev/zero", ["--station", "character device"]),
    ("calibrate --tip D --readings 1000000000", ["--readings", "from 10 to 100000"]),
    ("deposit-check --tip D --image {fifo}", ["--image", "FIFO"]),
    ("deposit-check --tip D --image /dev/zero", ["--image", "character device"]),
    ("simulate --runs 1000000000", ["--runs 1000000000", "memory", "available", "at most"]),
    ("simulate --max-episodes 100000", ["--max-episodes", "from 1 to 10000"]),
    ("simulate --shards 100000", ["--shards", "from 1 to 1024"]),
    ("simulate --trajectory {fifo}", ["--trajectory", "FIFO"]),
    ("simulate --turn nan", ["--turn", "finite number from -720 to 720"]),
    ("simulate --bend 1e9", ["--bend", "finite number from -720 to 720"]),
    ("simulate --bend ninety", ["--bend", "not a number"]),
    ("simulate --steepness 0", ["--steepness", "finite positive"]),
    ("simulate --steepness inf", ["--steepness", "finite positive"]),
    ("simulate --tips {fifo}", ["--tips", "FIFO"]),
    ("simulate --tips /dev/zero", ["--tips", "character device"]),
    ("simulate --tips populashun", ["--tips", "no such tip ranges file", "single or population"]),
    ("simulate --tips population --turn 30", ["--turn describe the single tip", "--tips FILE"]),
    ("simulate --tips population --tip-strength 2", ["--tip-strength", "cannot be combined with --tips population"]),
    ("simulate --trajectory /dev/zero", ["--trajectory", "character device"]),
    ("simulate --out {fifo}", ["{fifo}", "FIFO"]),
    ("simulate --out /dev/full", ["/dev/full", "not a results file"]),
    ("simulate --save-agent /proc/pretrained", ["/proc/pretrained", "cannot be written"]),
    ("simulate --save-agent {file}", ["a-file", "is a file"]),
    ("simulate --agent plan --agent-option particles", ["--agent-option", "is not NAME=VALUE"]),
    ("simulate --agent plan --agent-option =3", ["--agent-option", "is not NAME=VALUE"]),
    ("simulate --agent plan --agent-option particles=", ["--agent-option", "is not NAME=VALUE"]),
    ("simulate --agent plan --agent-option particles=many", ["particles takes a whole number"]),
    ("simulate --agent plan --agent-option particles=1", ["particles must be a whole number from 2 to 100000"]),
    ("simulate --agent plan --agent-option gamma=0.9", ["'gamma' is not a setting of the corridor planner"]),
    ("simulate --agent plan --agent-option edge=1 --agent-option edge=2", ["edge is given twice"]),
    ("simulate --agent-option particles=64", ["'particles' is not a setting of the q-network agents"]),
    ("simulate --agent-option gamma=nan", ["gamma takes a finite number"]),
    ("simulate --agent-option bounded_target=no", ["--bounded-target or --paper-target"]),
    ("simulate --agent all --agent-option model_fraction=0.5", ["rupture-avoidance variant has no environment model"]),
    ("simulate --agent plan --agent-option particles=100000 --runs 100000",
     ["--runs 100000", "memory", "available", "at most"]),
    ("report {fifo}", ["{fifo}", "not a regular file"]),
    ("report /dev/zero", ["/dev/zero", "not a regular file"]),
    ("report {deep}", ["deep.json", "nested too deeply"]),
    ("report {binary}", ["binary.json", "not UTF-8"]),
    ("report {huge_int}", ["huge-int.json", "not valid JSON"]),
]


@pytest.mark.parametrize("command, fragments", CASES, ids=[c for c, _ in CASES])
def test_bad_input_is_one_line_and_exit_2(places, command, fragments):
    argv = [part.format(**places) for part in command.split()]
    if argv[0] in ("lift", "calibrate", "deposit-check"):
        argv += ["--profiles", places["profiles"]]
    result = nanofab(*argv, timeout=60)
    one_error_line(result, *(f.format(**places) for f in fragments))
    assert not os.path.exists(places["profiles"])  # refused before anything was created


@pytest.mark.parametrize("note", ["\x1b[31mred", "two\nlines", "\x1b]0;title\x07"])
def test_a_note_with_control_characters_is_refused_and_nothing_is_stored(places, note):
    one_error_line(nanofab("deposit-check", "--tip", "D", "--profiles", places["profiles"], "--vacancy",
                           "--note", note), "--note", "control character")


@pytest.mark.skipif(not os.path.exists("/proc/version"), reason="needs procfs")
def test_targets_that_refuse_writes_are_refused_up_front_even_for_root(places):
    one_error_line(nanofab("lift", "--tip", "D", "--profiles", places["profiles"], "--log", "/proc/version"),
                   "--log", "cannot be written")
    one_error_line(nanofab("simulate", "--out", "/proc/results.json"), "/proc/results.json", "cannot be written")


def test_an_error_line_never_carries_a_terminal_escape(places):
    result = nanofab("report", places["root"] + "/\x1b]0;pwned\x07.json")
    one_error_line(result, "no such results file", "\\x1b]0;pwned\\x07")
    assert "\x1b" not in result.stderr and "\x07" not in result.stderr


def test_report_json_is_strict_json(places, tmp_path):
    from nanofab_cli.benchmark.results import SCHEMA

    document = {"schema": SCHEMA, "settings": {"max_episodes": 2, "comment": float("nan"), "gain": float("inf")},
                "variants": [{"variant": "both", "runs": [
                    {"run": 0, "n": 2, "episode_lengths": [20, 140], "ruptures": [[0.3, 0.0, 2.0]],
                     "rupture_episodes": [1], "success_trajectory": [[0.0, 0.0, 0.0], [0.0, 0.0, 14.0]]}]}]}
    path = tmp_path / "r.json"
    path.write_text(json.dumps(document))
    result = nanofab("report", str(path), "--format", "json")
    assert result.returncode == 0, result.stderr

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    parsed = json.loads(result.stdout, parse_constant=refuse)
    assert parsed["settings"]["comment"] is None and parsed["settings"]["gain"] is None
    assert parsed["groups"][0]["successes"] == 1
