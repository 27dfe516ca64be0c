"""How `lift` and `calibrate` end when a stop signal cuts them short, or the terminal goes away under them.

A SIGHUP means the terminal (or the SSH connection) is gone: every write to stdout or stderr may then
fail (EIO, EPIPE; rich even exits the program on a broken pipe). The return to the origin and the save
must not wait on the operator's screen, so what is printed from here on is printed `quietly`: the first
write that fails points stdout and stderr at /dev/null, and the run goes on without them.
"""

from __future__ import annotations

import os
import sys
from typing import Any, Callable, NoReturn

from drivers.signals import describe
from nanofab_cli.cli.console import console, error_console


def silence_terminal() -> None:
    """Point stdout and stderr at /dev/null, so that the writes left (Python's last flush too) cannot fail."""
    console.quiet = error_console.quiet = True
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for stream in (sys.stdout, sys.stderr):
            try:
                os.dup2(devnull, stream.fileno())
            except (OSError, ValueError):  # no such stream: nothing to silence
                pass
    finally:
        os.close(devnull)


def quietly(action: Callable[..., Any], *args: Any) -> None:
    """Run `action` (something that prints); if the terminal is gone, silence it and go on."""
    already_quiet = console.quiet or error_console.quiet
    try:
        action(*args)
    except OSError:
        silence_terminal()
    except SystemExit:
        # rich's answer to a broken pipe (Console.on_broken_pipe) is to go quiet and exit.
        if already_quiet or not (console.quiet or error_console.quiet):
            raise
        silence_terminal()


def quiet_observer(observer: Callable[[Any], None]) -> Callable[[Any], None]:
    """An engine observer whose output failing does not stop the run."""

    def observe(event: Any) -> None:
        quietly(observer, event)

    return observe


def with_where_left(error: BaseException) -> str:
    """An error's message, and where its microscope left the tip where the station says (drivers' `where_left`)."""
    where_left = getattr(error, "where_left", None)
    return f"{error}; {where_left}" if where_left else str(error)


def stopped_line(signum: int, kept: str) -> str:
    """The one line of a run a stop signal ended, e.g. 'nanofab: stopped: terminated (SIGTERM); ...'."""
    return f"nanofab: stopped: {describe(signum)}; {kept}"


def end(line: str | None, code: int) -> NoReturn:
    """Exit with `code` after one line on stderr, if it can still be printed."""
    if line:
        quietly(lambda: error_console.print(line, markup=False, soft_wrap=True))
    sys.exit(code)
