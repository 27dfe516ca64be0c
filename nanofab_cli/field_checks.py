"""Checks of one field of a document read from a file, and the error that names the field.

Imports nothing of nanofab's, so that every layer may use it: the profile's schema (profile_schema.py)
and each agent kind's checks of its own arrays and configuration (agent/q_profile.py) raise the same
SchemaError, which the store turns into `FILE: FIELD: problem; what to do`.
"""

from __future__ import annotations

import math
from typing import Any


class SchemaError(ValueError):
    """One field of a profile's file holds what a profile may not: the field's path and the problem."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field, self.problem = field, problem


def found(value: Any) -> str:
    """A found value as the message shows it: its repr, cut to 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def is_int(value: Any) -> bool:
    """An integer, and not a bool (YAML and JSON `true` are not counts)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """An int or a float, and not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def integer(field: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """A whole number within [low, high] (either bound may be open-ended)."""
    if not is_int(value):
        raise SchemaError(field, f"must be a whole number, found {found(value)}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise SchemaError(field, f"must lie in [{low}, {high if high is not None else '...'}], found {value}")
    return value


def number(field: str, value: Any) -> float:
    """A finite number (ints included)."""
    if not is_number(value) or not math.isfinite(value):
        raise SchemaError(field, f"must be a finite number, found {found(value)}")
    return float(value)


def text(field: str, value: Any, optional: bool = True) -> str | None:
    """Text, or None where optional."""
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise SchemaError(field, f"must be text{' or null' if optional else ''}, found {found(value)}")
    return value


def choice(field: str, value: Any, allowed: tuple[str, ...]) -> str:
    """One of the allowed names."""
    if not isinstance(value, str) or value not in allowed:
        raise SchemaError(field, f"must be one of {', '.join(allowed)}, found {found(value)}")
    return value


def mapping(field: str, value: Any) -> dict:
    """A mapping whose keys are text."""
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise SchemaError(field, f"must be a mapping (name: value), found {found(value)}")
    return value


def sequence(field: str, value: Any) -> list:
    """A list."""
    if not isinstance(value, list):
        raise SchemaError(field, f"must be a list, found {found(value)}")
    return value
