"""deposit.image_record: the image of the layer is read only if it is a regular file."""

import hashlib
import os
import threading

import pytest

from nanofab_cli.deposit import DepositError, image_record


def refused_in_time(path, seconds=5.0):
    """image_record(path) in a thread: the DepositError message, or None if it hung (it would, reading a FIFO)."""
    outcome = {}

    def read():
        try:
            image_record(path)
        except DepositError as exc:
            outcome["message"] = str(exc)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(seconds)
    return None if reader.is_alive() else outcome.get("message", "read")


def test_a_fifo_as_the_image_is_refused_and_does_not_hang(tmp_path):
    fifo = tmp_path / "layer.png"
    os.mkfifo(fifo)
    message = refused_in_time(fifo)
    if message is None:  # release the reader that waits for a writer
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
    assert message == f"{fifo}: cannot read the image (not a regular file)"


def test_a_device_as_the_image_is_refused():
    with pytest.raises(DepositError, match="/dev/null: cannot read the image \\(not a regular file\\)"):
        image_record("/dev/null")


def test_an_image_behind_a_link_is_read(tmp_path):
    image = tmp_path / "scan_0042.png"
    image.write_bytes(b"\x89PNG fake")
    (tmp_path / "latest.png").symlink_to(image)
    record = image_record(tmp_path / "latest.png")
    assert record["sha256"] == hashlib.sha256(b"\x89PNG fake").hexdigest()
