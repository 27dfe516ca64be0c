"""An agent kind's settings given by name (`simulate --agent-option NAME=VALUE`), typed by its configuration.

A kind's configuration is a frozen dataclass of settings with defaults (the Q-agent's AgentConfig, the corridor
planner's PlannerConfig). `Options` says which of its fields a benchmark may set and how each variant takes
them; `parse` turns what a user wrote (text, or already a value) into the field's type and has the variant's
configuration check it, so that a bad setting is one line naming it before any run starts. No torch: the
registry and `simulate`'s checks read it before an agent is made.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Callable, Mapping

MAX_OPTIONS = 64
"""More settings than any configuration has: a longer list is a mistake, refused before it is read."""

_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")


@dataclass(frozen=True)
class Options:
    """The settings of one kind's configuration that a benchmark may give by name."""

    owner: str
    """The agent they belong to, as messages name it ("the corridor planner")."""
    configuration: type
    """Its configuration dataclass: each field with a default of type bool, int or float is a setting."""
    check: Callable[[str, Mapping[str, Any]], Any]
    """check(variant, typed options): builds the variant's configuration with them (a ValueError, in the
    configuration's words, if one is out of its bounds or the variant cannot take it)."""
    elsewhere: Mapping[str, str] = field(default_factory=dict)
    """Settings of the configuration that are given another way: name -> how (a message's end)."""

    def names(self) -> tuple[str, ...]:
        """The settings that may be given, in the configuration's order."""
        return tuple(f.name for f in fields(self.configuration)
                     if f.default is not MISSING and type(f.default) in (bool, int, float) and f.name not in self.elsewhere)

    def parse(self, variant: str, given: Mapping[str, Any]) -> dict[str, Any]:
        """`given` (name -> text or value) as typed values, checked by `variant`'s configuration; a ValueError
        of one line names the first setting that is unknown, of the wrong type or out of bounds."""
        if len(given) > MAX_OPTIONS:
            raise ValueError(f"{len(given)} agent options: {self.owner} has {len(self.names())} settings")
        names = self.names()
        typed: dict[str, Any] = {}
        for name, value in given.items():
            if name in self.elsewhere:
                raise ValueError(f"{name}: give it {self.elsewhere[name]}, not as an agent option")
            if name not in names:
                raise ValueError(f"{str(name)[:40]!r} is not a setting of {self.owner} (its settings are "
                                 f"{', '.join(names)})")
            default = self.configuration.__dataclass_fields__[name].default
            typed[name] = _typed(name, value, type(default))
        self.check(variant, typed)
        return typed


def _typed(name: str, value: Any, kind: type) -> bool | int | float:
    """`value` (text, or a value) as a `kind`; a ValueError names the setting and what it takes."""
    text = value.strip().lower() if isinstance(value, str) else None
    if kind is bool:
        if isinstance(value, bool):
            return value
        if text in _TRUE or text in _FALSE:
            return text in _TRUE
        raise ValueError(f"{name} takes true or false, found {_shown(value)}")
    if kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if text is not None and text.lstrip("+-").isdigit() and len(text) <= 20:
            return int(text)
        raise ValueError(f"{name} takes a whole number, found {_shown(value)}")
    number: float | None = None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number = float(value)
    elif text is not None and len(text) <= 40:
        try:
            number = float(text)
        except ValueError:
            number = None
    if number is None or not math.isfinite(number):
        raise ValueError(f"{name} takes a finite number, found {_shown(value)}")
    return number


def _shown(value: Any) -> str:
    return repr(value)[:40]
