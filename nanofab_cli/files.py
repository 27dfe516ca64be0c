"""Writing files so that a crash never leaves half of one, and refusing unwritable paths up front; reading a
file is drivers/files.py's (re-exported here).

Every OSError raised here names the file it was about (`exc.filename`), whichever call failed: a
full disk shows itself at a write or an fsync, where the operating system does not say which file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from drivers.files import NotRegularFileError, named, read_regular_file  # the one reader (drivers/files.py)

__all__ = ["NotRegularFileError", "read_regular_file", "write_durably", "write_atomically", "nearest_existing",
           "write_test_problem", "unwritable_reason"]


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
        raise named(exc, path) from None
    try:
        _write_all(fd, data)
        os.fsync(fd)
    except OSError as exc:
        raise named(exc, path) from None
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
        raise named(exc, exc.filename or path.parent) from None
    try:
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise named(exc, path) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
