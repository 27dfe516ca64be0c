"""The click parameter types the commands share: every option is checked here, once, where it enters.

A value that does not fit is refused before anything starts, with the option's name and what it
may hold (click turns `self.fail` into "Invalid value for '--seed': ...", and `main` into one
`nanofab: error:` line with exit code 2). The types stand for classes of input: a count has a
largest sensible value, a number must be finite, a file to read must be a regular file of a
bounded size (a FIFO or /dev/zero would hang or fill the memory), a file to write must be a
regular file or a new file in a folder that can be written (a write is tried).
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path

import click

from nanofab_cli.files import nearest_existing, write_test_problem
from drivers.simulated.corridor import MAX_TRAJECTORY_BYTES  # --trajectory: the loader's own bound
from drivers.simulated.population import MAX_ANGLE_DEGREES, MAX_RANGES_BYTES, MAX_STEEPNESS  # the tips' own bounds
from drivers.simulated.nonstationary import MAX_DRIFT_ANGSTROM_PER_STEP  # --drift: the model's own bound

SEED_MAX = 2**63 - 1
"""Seeds go to torch's Generator.manual_seed and numpy's SeedSequence/default_rng, which take 0 to 2**63 - 1 alike."""

MAX_EPISODES = 10_000
"""--max-episodes: the paper's limit is 150; a microscope does a few hundred episodes a day."""

MAX_READINGS = 100_000
"""calibrate --readings: 200 by default; a DMM reading takes milliseconds, so this is minutes to an hour."""

MAX_SHARDS = 1_024
"""simulate --shards: more shards than runs are never used, and each shard costs a process's start-up."""

TIP_STRENGTH_MAX = 100.0
"""--tip-strength multiplies the hose radii (0.75 and 1.75 Å); at 100 the corridor is wider than the lattice's reach."""

MAX_NOTE_CHARS = 2_000
"""deposit-check --note: a line or a paragraph."""

MAX_IMAGE_BYTES = 200 * 2**20
"""deposit-check --image: an STM image is a few MB; its SHA-256 is computed from the whole file in memory."""


MAX_STATION_BYTES = 2**20
"""--station: a station file is a few KB of YAML."""


def file_kind(mode: int) -> str:
    """What a stat mode is, in words: 'a regular file', 'a directory', 'a FIFO', 'a character device', ..."""
    for test, name in ((stat.S_ISREG, "a regular file"), (stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _megabytes(size: int) -> str:
    return f"{size / 2**20:.0f} MB" if size >= 2**20 else f"{size} bytes"


def _a(noun: str) -> str:
    return f"an {noun}" if noun[:1] in "aeiou" else f"a {noun}"


def input_file_problem(path: Path, what: str, max_bytes: int) -> str | None:
    """Why `path` cannot be read as a `what` (None if it can): missing, not a regular file, or too large."""
    try:
        st = os.stat(path)  # follows a symlink: a link to a regular file is a regular file to read
    except FileNotFoundError:
        return f"no such {what}"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc.__class__.__name__})"
    if not stat.S_ISREG(st.st_mode):
        return f"is {file_kind(st.st_mode)}, not a regular file; give the path of {_a(what)}"
    if st.st_size > max_bytes:
        return f"is {_megabytes(st.st_size)}, more than {_a(what)} may be ({_megabytes(max_bytes)})"
    if not os.access(path, os.R_OK):
        return "cannot be read (permission denied)"
    return None


def append_file_problem(path: Path) -> str | None:
    """Why lines could not be appended to `path` (None if they could): only a regular file, or a new one in a writable folder.

    An existing file is opened for appending (nothing is written to it); for a new file a temporary
    file is written in its folder and removed, and missing folders are created (a log may go into
    the profiles folder that the lift is about to create). A character device such as /dev/full is
    refused as not a regular file, so is a FIFO, which would block the run until something reads it.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:  # e.g. a path through a file ("a/file/log"), or a loop of links
        return f"cannot be written ({exc.strerror or exc.__class__.__name__})"
    if st is not None:
        if not stat.S_ISREG(st.st_mode):
            return f"is {file_kind(st.st_mode)}, not a regular file; give a file, or a new path in a writable folder"
        try:
            with open(path, "ab"):
                pass
        except OSError as exc:
            return f"cannot be written ({exc.strerror or exc.__class__.__name__})"
        return None
    folder = path.parent
    existing = nearest_existing(folder)
    if not existing.is_dir():
        return f"cannot be written: {existing} is not a folder"
    problem = write_test_problem(existing)
    if problem is not None:
        return f"the folder {existing} cannot be written ({problem})"
    if existing != folder:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            return f"the folder {folder} cannot be created ({exc.strerror or exc.__class__.__name__})"
    return None


class Count(click.ParamType):
    """A whole number from `minimum` to `maximum` (a bound of the quantity it counts)."""

    name = "integer"

    def __init__(self, minimum: int = 1, maximum: int | None = None, why: str = ""):
        self.minimum, self.maximum, self.why = minimum, maximum, why

    def convert(self, value, param, ctx):
        if isinstance(value, int) and not isinstance(value, bool):
            number = value
        else:
            try:
                number = int(str(value).strip(), 10)
            except ValueError:
                self.fail(f"{value!r} is not a whole number", param, ctx)
        if number < self.minimum or (self.maximum is not None and number > self.maximum):
            limit = f"from {self.minimum} to {self.maximum}" if self.maximum is not None else f"of at least {self.minimum}"
            self.fail(f"must be a whole number {limit}{self.why}, got {number}", param, ctx)
        return number


def named_setting(given: str) -> tuple[str, str]:
    """NAME=VALUE as (name, value), both stripped, the value left as text; a ValueError says it is not one."""
    name, equals, text = given.partition("=")
    name = name.strip()
    if not equals or not name.isidentifier() or not text.strip():
        raise ValueError(f"{given[:60]!r} is not NAME=VALUE (e.g. particles=1024)")
    return name, text.strip()


class NamedSetting(click.ParamType):
    """NAME=VALUE: a setting by name, the value left as text for whoever knows its type (`--agent-option`)."""

    name = "NAME=VALUE"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        try:
            return named_setting(str(value))
        except ValueError as exc:
            self.fail(str(exc), param, ctx)


class FiniteNumber(click.ParamType):
    """A finite number from `minimum` to `maximum` (an angle, say): NaN and infinities are refused, not passed on."""

    name = "number"

    def __init__(self, minimum: float, maximum: float):
        self.minimum, self.maximum = minimum, maximum

    def accepts(self, number: float) -> bool:
        return math.isfinite(number) and self.minimum <= number <= self.maximum

    def bounds(self) -> str:
        return f"a finite number from {self.minimum:g} to {self.maximum:g}"

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not self.accepts(number):
            self.fail(f"must be {self.bounds()}, got {value}", param, ctx)
        return number


class FinitePositive(FiniteNumber):
    """A finite number above 0 and at most `maximum`."""

    def __init__(self, maximum: float):
        super().__init__(0.0, maximum)

    def accepts(self, number: float) -> bool:
        return math.isfinite(number) and 0 < number <= self.maximum

    def bounds(self) -> str:
        return f"a finite positive number of at most {self.maximum:g}"


class TipSource(click.ParamType):
    """simulate --tips: 'single', 'population', or the path of a YAML file of ranges (a population from them)."""

    name = "single|population|FILE"

    def convert(self, value, param, ctx):
        if isinstance(value, Path):
            return value
        if value in ("single", "population"):
            return value
        path = Path(value)
        problem = input_file_problem(path, "tip ranges file", MAX_RANGES_BYTES)
        if problem:
            self.fail(f"{path}: {problem} (or give single or population)", param, ctx)
        return path


class InputFile(click.ParamType):
    """The path of a regular file of at most `max_bytes` to read (not a FIFO, a device or a folder)."""

    name = "file"

    def __init__(self, what: str, max_bytes: int):
        self.what, self.max_bytes = what, max_bytes

    def convert(self, value, param, ctx):
        path = Path(value)
        problem = input_file_problem(path, self.what, self.max_bytes)
        if problem:
            self.fail(f"{path}: {problem}", param, ctx)
        return path


class AppendFile(click.ParamType):
    """The path of a file to append lines to: a regular file, or a new one in a folder that can be written."""

    name = "file"

    def convert(self, value, param, ctx):
        path = Path(value)
        problem = append_file_problem(path)
        if problem:
            self.fail(f"{path}: {problem}", param, ctx)
        return path


class OneLineText(click.ParamType):
    """Text a person types, kept as typed: printable characters (tab allowed), valid UTF-8, at most `max_chars`."""

    name = "text"

    def __init__(self, max_chars: int):
        self.max_chars = max_chars

    def convert(self, value, param, ctx):
        text = str(value)
        if len(text) > self.max_chars:
            self.fail(f"at most {self.max_chars} characters, got {len(text)}", param, ctx)
        for character in text:
            if 0xD800 <= ord(character) <= 0xDFFF:  # undecodable bytes of the command line (surrogateescape)
                self.fail("is not valid UTF-8 text", param, ctx)
            if character != "\t" and (ord(character) < 0x20 or 0x7F <= ord(character) <= 0x9F):
                self.fail(f"holds the control character {character!r}; give one line of plain text", param, ctx)
        return text


def _prefixed(prefix: str):
    """An option group's help texts, each starting with `prefix` (lift: "Simulated microscope: ") or capitalised."""
    return lambda text: prefix + text if prefix else text[0].upper() + text[1:]


def _option_group(options: list):
    """A decorator applying `options` to a command, listed in this order."""

    def decorate(command):
        for option in reversed(options):  # applied bottom up: listed in this order
            command = option(command)
        return command

    return decorate


def tip_transform_options(prefix: str = ""):
    """--turn, --mirror, --bend and --steepness: a simulated tip's transforms (SimulatedTip), for lift and simulate.

    `prefix` starts each help text (lift: "Simulated microscope: "). The values arrive as turn_degrees,
    mirror, bend_degrees and steepness."""

    help_ = _prefixed(prefix)

    options = [
        click.option("--turn", "turn_degrees", type=ANGLE, default=0.0, show_default=True, metavar="DEG",
                     help=help_("turn the tip's trajectory about the z axis by DEG degrees.")),
        click.option("--mirror", is_flag=True, help=help_("mirror the tip's trajectory in the plane x = 0 (x becomes -x).")),
        click.option("--bend", "bend_degrees", type=ANGLE, default=0.0, show_default=True, metavar="DEG",
                     help=help_("turn the trajectory's heading with height, by DEG degrees in all between z = 3 and 14 Å.")),
        click.option("--steepness", type=STEEPNESS, default=1.0, show_default=True,
                     help=help_("scale the trajectory's lateral distances from the z axis (above 1 it leans more).")),
    ]

    return _option_group(options)


def nonstationarity_options(prefix: str = ""):
    """--tip-changes and --drift: how a simulated tip changes and drifts (drivers/simulated/nonstationary.py).

    For lift and simulate; `prefix` as in tip_transform_options. The values arrive as tip_changes, drift."""

    help_ = _prefixed(prefix)

    options = [
        click.option("--tip-changes", "tip_changes", type=PROBABILITY, default=0.0, show_default=True, metavar="P",
                     help=help_("before each episode, with probability P, the apex changes: the tip becomes a "
                                "neighbour of itself (turned by up to ±30°, strength times 0.85-1.15); the agent "
                                "is not told.")),
        click.option("--drift", "drift", type=DRIFT, default=0.0, show_default=True, metavar="V",
                     help=help_("the true tip drifts from the commanded one by V Å per step, in the plane of the "
                                "layer, along a heading that wanders between episodes; each episode starts at the "
                                "bonding point again.")),
    ]

    return _option_group(options)


SEED = Count(0, SEED_MAX, why=" (2**63 - 1)")
"""--seed of lift, calibrate and simulate."""
EPISODES = Count(1, MAX_EPISODES)
"""--max-episodes of lift and simulate."""
TIP_STRENGTH = FinitePositive(TIP_STRENGTH_MAX)
"""--tip-strength of lift and simulate."""
TRAJECTORY = InputFile("trajectory file", MAX_TRAJECTORY_BYTES)
"""--trajectory of lift and simulate."""
ANGLE = FiniteNumber(-MAX_ANGLE_DEGREES, MAX_ANGLE_DEGREES)
"""--turn and --bend of simulate, in degrees."""
STEEPNESS = FinitePositive(MAX_STEEPNESS)
"""--steepness of simulate."""
PROBABILITY = FiniteNumber(0.0, 1.0)
"""--tip-changes of lift and simulate."""
DRIFT = FiniteNumber(0.0, MAX_DRIFT_ANGSTROM_PER_STEP)
"""--drift of lift and simulate, Å per step."""
TIPS = TipSource()
"""--tips of simulate."""
STATION = InputFile("station file", MAX_STATION_BYTES)
"""--station of lift and calibrate."""
