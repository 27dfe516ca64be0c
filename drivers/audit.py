"""The audit log: every command sent to an instrument, with a timestamp, appended to a file."""

from __future__ import annotations

import datetime as _dt
import threading
from pathlib import Path


class AuditLog:
    """Appends `time<TAB>instrument<TAB>command` lines; flushed per line so a crash loses nothing sent."""

    def __init__(self, path: str | Path | None):
        self.path = None if path is None else Path(path)
        self._lock = threading.Lock()
        self._file = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "a", buffering=1)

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
