"""Reading a file that a person names or that a program left: only a regular file, within a size, at once.

One reader for every file nanofab reads whole (station files, trajectories, results files, profile
files, images): it opens with O_NONBLOCK, so that a FIFO never waits for a writer, asks fstat what the
path holds before reading a byte (a folder, a FIFO, a device such as /dev/zero or a socket is refused),
refuses a file larger than the caller's bound before reading it (and one that grows past it while being
read), and, unless asked to follow them, opens with O_NOFOLLOW, so that a symbolic link is refused
(OSError ELOOP). Every OSError raised names the file (`exc.filename`); each caller words it for its
own users.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

CHUNK_BYTES = 1 << 20
"""Read in pieces: one os.read returns at most about 2 GB."""


class NotRegularFileError(OSError):
    """A path that should hold a file holds a folder, a FIFO, a device or a socket."""


class FileTooLargeError(OSError):
    """A file larger than its reader allows; `size` is its size in bytes (at least what was read)."""

    def __init__(self, path: Path | str, size: int, limit: int):
        super().__init__(errno.EFBIG, f"{size} bytes, more than the {limit} allowed", str(path))
        self.size, self.limit = size, limit


def refusal(exc: OSError, path: Path | str, noun: str, remedy: str) -> str:
    """One line saying why read_regular_file refused `path`, a `noun` ("results file"), with what to give instead.

    The size of a file too large is in MB when its bound is (a MB or more), else in bytes."""
    if isinstance(exc, FileNotFoundError):
        return f"{path}: no such {noun}"
    if isinstance(exc, NotRegularFileError):
        return f"{path}: not a regular file; {remedy}"
    if isinstance(exc, FileTooLargeError):
        if exc.limit >= 2**20:
            return f"{path}: {exc.size / 2**20:.0f} MB, more than a {noun} may be ({exc.limit / 2**20:.0f} MB)"
        return f"{path}: {exc.size} bytes, more than a {noun} may be ({exc.limit} bytes)"
    return f"{path}: cannot be read ({exc.strerror or exc.__class__.__name__})"


def named(exc: OSError, path: Path | str) -> OSError:
    """`exc` again, with `path` as its filename (and its errno, so FileNotFoundError stays one)."""
    return OSError(exc.errno, exc.strerror or str(exc), str(path))


def read_regular_file(path: Path | str, follow_links: bool = False, max_bytes: int | None = None) -> bytes:
    """The bytes of the regular file `path`: NotRegularFileError, FileTooLargeError or a named OSError otherwise.

    A symbolic link raises OSError(ELOOP) unless `follow_links`; `max_bytes` None reads any size.
    """
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | (0 if follow_links else os.O_NOFOLLOW)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise named(exc, path) from None
    try:
        status = os.fstat(fd)
        if not stat.S_ISREG(status.st_mode):
            raise NotRegularFileError(errno.EINVAL, "not a regular file", str(path))
        if max_bytes is not None and status.st_size > max_bytes:
            raise FileTooLargeError(path, status.st_size, max_bytes)
        chunks, size = [], 0
        while chunk := os.read(fd, CHUNK_BYTES):
            chunks.append(chunk)
            size += len(chunk)
            if max_bytes is not None and size > max_bytes:  # it grew while being read
                raise FileTooLargeError(path, size, max_bytes)
        return b"".join(chunks)
    except (NotRegularFileError, FileTooLargeError):
        raise
    except OSError as exc:
        raise named(exc, path) from None
    finally:
        os.close(fd)
