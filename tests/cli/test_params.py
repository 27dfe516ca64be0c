"""The shared click parameter types: each refuses the class of values it stands for, and passes the rest."""

import os

import click
import pytest

from nanofab_cli import files
from nanofab_cli.cli import params


def convert(kind, value):
    return kind.convert(value, None, None)


def refused(kind, value, *fragments):
    with pytest.raises(click.BadParameter) as caught:
        convert(kind, value)
    for fragment in fragments:
        assert fragment in str(caught.value.message), (fragment, caught.value.message)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e400", "0", "-1", "100.5", "abc", ""])
def test_tip_strength_is_finite_positive_and_bounded(value):
    refused(params.TIP_STRENGTH, value, "finite positive" if value != "abc" and value != "" else "not a number")


@pytest.mark.parametrize("value, expected", [("1", 1.0), ("0.8", 0.8), ("2.5e0", 2.5), ("100", 100.0)])
def test_tip_strength_accepts_the_numbers_a_person_writes(value, expected):
    assert convert(params.TIP_STRENGTH, value) == expected


def test_seeds_are_the_range_torch_and_numpy_both_take():
    import numpy as np
    import torch

    for value in ("-5", str(2**63), "1.5", "x"):
        refused(params.SEED, value)
    for value in ("0", "7", str(2**63 - 1)):
        seed = convert(params.SEED, value)
        torch.Generator().manual_seed(seed)
        np.random.default_rng(seed)
        np.random.SeedSequence([seed, 0, 2]).generate_state(1)


def test_counts_name_their_range():
    refused(params.EPISODES, str(10**12), "from 1 to 10000", str(10**12))
    refused(params.EPISODES, "0", "from 1 to 10000")
    assert convert(params.EPISODES, "150") == 150
    refused(params.Count(1), "1e9", "not a whole number")


def test_an_input_file_must_be_a_regular_file_of_bounded_size(tmp_path):
    kind = params.InputFile("image file", max_bytes=10)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    refused(kind, str(fifo), "is a FIFO, not a regular file")
    refused(kind, "/dev/zero", "is a character device")
    refused(kind, str(tmp_path), "is a directory")
    refused(kind, str(tmp_path / "missing.png"), "no such image file")
    big = tmp_path / "big.png"
    big.write_bytes(b"x" * 11)
    refused(kind, str(big), "more than an image file may be")
    small = tmp_path / "small.png"
    small.write_bytes(b"x" * 10)
    assert convert(kind, str(small)) == small
    link = tmp_path / "link.png"
    link.symlink_to(small)
    assert convert(kind, str(link)) == link  # a link to a regular file is one to read


def test_an_append_file_is_a_regular_file_or_new_in_a_writable_folder(tmp_path):
    kind = params.AppendFile()
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    refused(kind, str(fifo), "is a FIFO")
    refused(kind, "/dev/full", "is a character device")
    refused(kind, str(tmp_path), "is a directory")
    (tmp_path / "file").write_text("")
    refused(kind, str(tmp_path / "file" / "steps.log"), "cannot be written")
    existing = tmp_path / "steps.log"
    existing.write_text("kept\n")
    assert convert(kind, str(existing)) == existing
    assert existing.read_text() == "kept\n"  # checking appends nothing
    assert convert(kind, str(tmp_path / "new.log")) == tmp_path / "new.log"
    assert convert(kind, str(tmp_path / "runs" / "today" / "steps.log"))
    assert (tmp_path / "runs" / "today").is_dir() and not list((tmp_path / "runs" / "today").iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "file", "runs", "steps.log"]  # no test file left


@pytest.mark.skipif(not os.path.exists("/proc/version"), reason="needs procfs")
def test_a_target_that_refuses_writes_is_refused_even_for_root():
    refused(params.AppendFile(), "/proc/version", "cannot be written")
    refused(params.AppendFile(), "/proc/new.log", "cannot be written")


def test_a_failing_write_test_is_refused(tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.tempfile, "NamedTemporaryFile", full)
    refused(params.AppendFile(), str(tmp_path / "new.log"), "No space left on device")


@pytest.mark.parametrize("note", ["\x1b[31m", "a\nb", "\x1b]0;title\x07", "\x9b2J", "bad \udcff byte", "x" * 2001])
def test_a_note_is_one_line_of_plain_text(note):
    refused(params.OneLineText(2000), note)


@pytest.mark.parametrize("note", ["[/]x", "[bold]", "clean vacancy\tnext to a step", "Fläche ok ✓"])
def test_a_note_keeps_brackets_and_any_printable_text(note):
    assert convert(params.OneLineText(2000), note) == note

