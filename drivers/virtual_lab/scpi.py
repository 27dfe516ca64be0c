"""A small SCPI command parser for the emulated instruments: headers, short and long forms, an error queue.

A header spec is written as the manuals write it: nodes separated by `:`, the short form in capitals
(`VOLTage` matches VOLT and VOLTAGE), `[NODE]` optional, `#` after a node a numeric suffix (a channel).
"""

from __future__ import annotations

import re
from collections import deque
from typing import Callable

NO_ERROR = '+0,"No error"'
UNDEFINED_HEADER = '-113,"Undefined header"'
SUFFIX_OUT_OF_RANGE = '-114,"Header suffix out of range"'
ILLEGAL_VALUE = '-224,"Illegal parameter value"'
DATA_OUT_OF_RANGE = '-222,"Data out of range"'
QUEUE_LENGTH = 20


def _keyword(word: str) -> str:
    short = re.match(r"[*A-Z0-9]*", word).group(0)
    rest = word[len(short):].upper()
    return re.escape(short) + (f"(?:{rest})?" if rest else "")


def header_pattern(spec: str) -> re.Pattern:
    """The regex of a header spec such as `[SOURce#]:VOLTage[:LEVel][:IMMediate]`."""
    pieces = []
    for optional_node, node in re.findall(r"\[:?([^\]]+)\]|:?([^:\[]+)", spec):
        optional = bool(optional_node)
        name = optional_node or node
        suffix = name.endswith("#")
        piece = ":" + _keyword(name.rstrip("#")) + (r"(\d*)" if suffix else "")
        pieces.append(f"(?:{piece})?" if optional else piece)
    return re.compile("".join(pieces))


class CommandError(Exception):
    """A command the emulated instrument refuses; its text is the error-queue entry."""


Handler = Callable[[list[int], str], "str | None"]


class ScpiInstrument:
    """Routes header -> handler, keeps an error queue, answers *IDN?, *CLS, *OPC? and SYST:ERR?."""

    def __init__(self, identity: str):
        self.identity = identity
        self.errors: deque[str] = deque()
        self._routes: list[tuple[re.Pattern, bool, Handler]] = []
        self.route("*IDN", True, lambda n, a: self.identity)
        self.route("*OPC", True, lambda n, a: "1")
        self.route("*CLS", False, lambda n, a: self.errors.clear())
        self.route("*RST", False, lambda n, a: self.reset())
        self.route("SYSTem:ERRor[:NEXT]", True, lambda n, a: self.errors.popleft() if self.errors else NO_ERROR)

    def route(self, spec: str, query: bool, handler: Handler) -> None:
        self._routes.append((header_pattern(spec), query, handler))

    def reset(self) -> None:
        """*RST: back to the power-on state."""

    def push_error(self, entry: str) -> None:
        if len(self.errors) < QUEUE_LENGTH:
            self.errors.append(entry)

    def handle(self, line: str) -> str | None:
        """Execute a line (commands separated by `;`); the replies of its queries joined by `;`, or None."""
        replies = []
        for command in line.split(";"):
            command = command.strip()
            if not command:
                continue
            header, _, arguments = command.partition(" ")
            query = header.endswith("?")
            header = ":" + header.rstrip("?").lstrip(":").upper()
            for pattern, is_query, handler in self._routes:
                match = pattern.fullmatch(header)
                if match and is_query == query:
                    suffixes = [int(g) if g else 1 for g in match.groups()]
                    try:
                        reply = handler(suffixes, arguments.strip())
                    except CommandError as exc:
                        self.push_error(str(exc))
                        reply = None
                    if query and reply is not None:
                        replies.append(reply)
                    break
            else:
                self.push_error(UNDEFINED_HEADER)
        return ";".join(replies) if replies else None


def parse_number(text: str) -> float:
    """An SCPI numeric argument; CommandError if it is none."""
    try:
        value = float(text)
    except ValueError:
        raise CommandError(ILLEGAL_VALUE) from None
    if value != value or value in (float("inf"), float("-inf")):
        raise CommandError(ILLEGAL_VALUE)
    return value


def parse_bool(text: str) -> bool:
    value = text.strip().upper()
    if value in ("1", "ON"):
        return True
    if value in ("0", "OFF"):
        return False
    raise CommandError(ILLEGAL_VALUE)
