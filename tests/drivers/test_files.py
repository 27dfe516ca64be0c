"""drivers/files.py: the one reader of whole files refuses what is not a regular file, before reading it."""

import errno
import os
import threading

import pytest

from drivers.files import FileTooLargeError, NotRegularFileError, read_regular_file


def test_a_regular_file_is_read_whole(tmp_path):
    path = tmp_path / "f.txt"
    data = os.urandom(3 * (1 << 20) + 17)  # more than one chunk
    path.write_bytes(data)
    assert read_regular_file(path) == data
    assert read_regular_file(path, max_bytes=len(data)) == data


def test_a_file_over_the_bound_is_refused_with_its_size(tmp_path):
    path = tmp_path / "big"
    path.write_bytes(b"x" * 1001)
    with pytest.raises(FileTooLargeError) as caught:
        read_regular_file(path, max_bytes=1000)
    assert caught.value.size == 1001 and caught.value.limit == 1000 and caught.value.filename == str(path)


def test_a_fifo_is_refused_at_once_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    outcome = []
    reader = threading.Thread(target=lambda: outcome.append(pytest.raises(NotRegularFileError,
                                                                          read_regular_file, fifo)))
    reader.start()
    reader.join(timeout=5)
    assert not reader.is_alive() and outcome


def test_a_folder_and_a_device_are_refused(tmp_path):
    with pytest.raises(NotRegularFileError):
        read_regular_file(tmp_path)
    with pytest.raises(NotRegularFileError):
        read_regular_file("/dev/zero", follow_links=True)  # it would never end


def test_a_link_is_refused_unless_links_are_followed(tmp_path):
    target = tmp_path / "target"
    target.write_bytes(b"data")
    link = tmp_path / "link"
    link.symlink_to(target)
    with pytest.raises(OSError) as caught:
        read_regular_file(link)
    assert caught.value.errno == errno.ELOOP and caught.value.filename == str(link)
    assert read_regular_file(link, follow_links=True) == b"data"


def test_a_missing_file_is_a_file_not_found_error_naming_it(tmp_path):
    with pytest.raises(FileNotFoundError) as caught:
        read_regular_file(tmp_path / "none")
    assert caught.value.filename == str(tmp_path / "none")


def test_a_refusal_is_one_line_that_names_the_file_and_what_to_give(tmp_path):
    from drivers.files import refusal

    def refused(path, **kwargs):
        try:
            read_regular_file(path, **kwargs)
        except OSError as exc:
            return refusal(exc, path, "results file", "give a results file")
        raise AssertionError("read")

    big = tmp_path / "big"
    big.write_bytes(b"x" * (3 * 2**20))
    assert refused(tmp_path / "none") == f"{tmp_path / 'none'}: no such results file"
    assert refused(tmp_path) == f"{tmp_path}: not a regular file; give a results file"
    assert refused(big, max_bytes=2**20) == f"{big}: 3 MB, more than a results file may be (1 MB)"
    assert refused(big, max_bytes=1000) == f"{big}: {3 * 2**20} bytes, more than a results file may be (1000 bytes)"
    link = tmp_path / "link"
    link.symlink_to(big)
    assert refused(link).startswith(f"{link}: cannot be read (")
