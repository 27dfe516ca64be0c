"""The audit log: every command sent to an instrument, with a timestamp, appended to a file."""

from __future__ import annotations

import datetime as _dt
import os
import threading
from pathlib import Path

from drivers.errors import DriverError


class AuditLog:
    """Appends `time<TAB>instrument<TAB>command` lines; flushed per line so a crash loses nothing sent."""

    def __init__(self, path: str | Path | None):
        self.path = None if path is None else Path(path)
        self._lock = threading.Lock()
        self._file = None
        if self.path is not None:
            # Never through a link: a link planted at the log's name would have the commands appended to
            # (and so written into) whatever file it points at.
            flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                fd = os.open(self.path, flags, 0o644)
            except OSError as exc:
                reason = "it is a symbolic link; remove it" if os.path.islink(self.path) else exc.strerror
                raise DriverError(f"{self.path}: the audit log cannot be opened ({reason}); nothing was sent") from None
            self._file = os.fdopen(fd, "a", buffering=1)

    def record(self, instrument: str, command: str) -> None:
        if self._file is None:
            return
        stamp = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="microseconds")
        with self._lock:
            self._file.write(f"{stamp}\t{instrument}\t{command}\n")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
