import hashlib

from nanofab_cli.agent import Agent, AgentConfig
from nanofab_cli.deposit import experiment_state
from nanofab_cli.store import TipMemory, TipStore
from tests.cli.helpers import nanofab, one_error_line


def tip_with_successes(root, tip="D", experiments=2):
    memory = TipMemory(tip=tip, agent_state=Agent(AgentConfig(), 1).state_dict())
    for number in range(1, experiments + 1):
        memory.experiments.append({"number": number, "state": "success", "n": 3, "started": "t0", "ended": "t1",
                                   "confirmation": None})
        for episode in (1, 2, 3):
            memory.episodes.append({"experiment": number, "episode": episode,
                                    "outcome": "success" if episode == 3 else "rupture",
                                    "steps": 140, "final_position": [-7.2, -7.5, 14.0]})
    memory.experiments.append({"number": experiments + 1, "state": "limit", "n": None, "confirmation": None})
    TipStore.for_tip(root, tip).save(memory)
    return memory


def test_confirms_the_last_unconfirmed_success_with_image_and_note(tmp_path):
    tip_with_successes(tmp_path)
    image = tmp_path / "layer.png"
    image.write_bytes(b"\x89PNG fake image")
    result = nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy", "--image", str(image),
                     "--note", "clean vacancy")
    assert result.returncode == 0, result.stderr
    assert "experiment 2" in result.stdout and "confirmed" in result.stdout
    experiments = TipStore.for_tip(tmp_path, "D").load().experiments
    confirmation = experiments[1]["confirmation"]
    assert confirmation["vacancy"] is True and confirmation["tip_changed"] is False
    assert confirmation["image"]["sha256"] == hashlib.sha256(image.read_bytes()).hexdigest()
    assert confirmation["note"] == "clean vacancy"
    assert experiments[0]["confirmation"] is None  # the earlier one is next


def test_no_vacancy_rejects_and_a_changed_tip_excludes(tmp_path):
    tip_with_successes(tmp_path)
    assert nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--no-vacancy").returncode == 0
    assert nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy",
                   "--tip-changed").returncode == 0
    states = [experiment_state(e) for e in TipStore.for_tip(tmp_path, "D").load().experiments]
    assert states == ["excluded", "rejected", "agent failure"]
    listing = nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--list")
    assert "excluded" in listing.stdout and "rejected" in listing.stdout and "agent failure" in listing.stdout


def test_nothing_to_confirm(tmp_path):
    tip_with_successes(tmp_path, experiments=1)
    assert nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy").returncode == 0
    one_error_line(nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy"),
                   "no unconfirmed success")


def test_no_such_tip_and_unreadable_image(tmp_path):
    one_error_line(nanofab("deposit-check", "--tip", "Z", "--profiles", str(tmp_path), "--vacancy"), "no such tip")
    tip_with_successes(tmp_path)
    before = TipStore.for_tip(tmp_path, "D").current_generation()
    one_error_line(nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy",
                           "--image", str(tmp_path / "missing.png")), "missing.png")
    assert TipStore.for_tip(tmp_path, "D").current_generation() == before


def test_without_a_terminal_the_flags_must_answer(tmp_path):
    tip_with_successes(tmp_path)
    one_error_line(nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path)), "--vacancy")


def test_a_note_that_looks_like_markup_is_stored_and_listed_as_text(tmp_path):
    tip_with_successes(tmp_path)
    result = nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy", "--note", "[/]x [bold]")
    assert result.returncode == 0, result.stderr
    assert TipStore.for_tip(tmp_path, "D").load().experiments[1]["confirmation"]["note"] == "[/]x [bold]"
    listing = nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--list")
    assert listing.returncode == 0, listing.stderr
    assert "[/]x [bold]" in listing.stdout


def test_escape_sequences_in_a_stored_note_are_listed_as_escapes(tmp_path):
    memory = tip_with_successes(tmp_path)
    memory.experiments[0]["confirmation"] = {"vacancy": True, "tip_changed": False, "image": None,
                                             "note": "\x1b]0;title\x07\x1b[31mred", "recorded": "t2"}
    memory.experiments[1]["ended"] = "[/]t1"
    TipStore.for_tip(tmp_path, "D").save(memory)
    listing = nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--list", env={"COLUMNS": "300"})
    assert listing.returncode == 0, listing.stderr
    assert "\x1b" not in listing.stdout and "\x07" not in listing.stdout
    assert "\\x1b]0;title\\x07\\x1b[31mred" in listing.stdout and "[/]t1" in listing.stdout
    confirm = nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy")
    assert confirm.returncode == 0, confirm.stderr
    assert "at [/]t1" in confirm.stdout  # the line that names the success prints file text as text


def test_an_image_is_a_regular_file(tmp_path):
    import os

    tip_with_successes(tmp_path)
    before = TipStore.for_tip(tmp_path, "D").current_generation()
    fifo = tmp_path / "image.fifo"
    os.mkfifo(fifo)
    for image in (str(fifo), "/dev/zero", str(tmp_path)):
        one_error_line(nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy",
                               "--image", image, timeout=30), "--image", "not a regular file")
    assert TipStore.for_tip(tmp_path, "D").current_generation() == before
