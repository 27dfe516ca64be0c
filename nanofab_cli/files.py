"""Writing files so that a crash never leaves half of one, reading them without following links, and
refusing unwritable paths up front.

Every OSError raised here names the file it was about (`exc.filename`), whichever call failed: a
full disk shows itself at a write or an fsync, where the operating system does not say which file.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path


class NotRegularFileError(OSError):
    """A path that should hold a file holds a folder, a FIFO, a device or a socket."""


def _named(exc: OSError, path: Path | str) -> OSError:
    """`exc` again, with `path` as its filename (and the same subclass: FileExistsError stays one)."""
    return OSError(exc.errno, exc.strerror or str(exc), str(path))


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def write_durably(path: Path, data: bytes) -> None:
    """Create `path`, write `data` and fsync it (for files inside a folder that is switched in atomically).

    The file must not exist yet: O_EXCL never opens an existing file, a symbolic link included, so
    nothing is written through a link that someone left at `path`.
    """
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise _named(exc, path) from None
    try:
        _write_all(fd, data)
        os.fsync(fd)
    except OSError as exc:
        raise _named(exc, path) from None
    finally:
        os.close(fd)


def write_atomically(path: Path, data: bytes) -> None:
    """Write to a temporary file beside `path`, fsync, and rename it into place.

    The rename replaces whatever `path` was, a symbolic link included (the link, never what it points to).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise _named(exc, exc.filename or path.parent) from None
    try:
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _named(exc, path) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_regular_file(path: Path, follow_links: bool = False) -> bytes:
    """The bytes of the regular file `path`, never through a symbolic link unless `follow_links`.

    A link raises OSError(ELOOP); a folder, FIFO or device raises NotRegularFileError before anything
    is read from it (a FIFO would wait for a writer for ever, /dev/zero never ends).
    """
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | (0 if follow_links else os.O_NOFOLLOW)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise _named(exc, path) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise NotRegularFileError(errno.EINVAL, "not a regular file", str(path))
        chunks = []
        while chunk := os.read(fd, 1 << 20):
            chunks.append(chunk)
        return b"".join(chunks)
    except NotRegularFileError:
        raise
    except OSError as exc:
        raise _named(exc, path) from None
    finally:
        os.close(fd)


def nearest_existing(path: Path) -> Path:
    """`path` itself if it exists, else the nearest of its parent folders that does."""
    existing = Path(path)
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    return existing


def write_test_problem(folder: Path) -> str | None:
    """Write, sync and remove a small temporary file in `folder`: why that failed (its strerror), or None.

    A real write, because os.access says yes to root everywhere, /proc included, and knows nothing
    of a full disk or a read-only mount.
    """
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".nanofab-write-test.") as probe:
            probe.write(b"nanofab write test\n")
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as exc:
        return exc.strerror or exc.__class__.__name__
    return None


def unwritable_reason(path: Path) -> str | None:
    """Why `path` could not be created and written later (None if it could): checked before any work."""
    path = Path(path)
    existing = nearest_existing(path.parent if str(path.parent) else Path("."))
    if not existing.is_dir():
        return f"{existing} is not a folder"
    problem = write_test_problem(existing)
    return None if problem is None else f"the folder {existing} cannot be written ({problem})"
