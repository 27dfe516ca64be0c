"""The results file of `simulate` and the statistics of Fig. 2D as a table."""

from __future__ import annotations

import json
import math
import os
import platform
import tempfile
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from drivers.files import read_regular_file, refusal
from drivers.simulated.population import MAX_ANGLE_DEGREES, MAX_DRAWS, MAX_STEEPNESS, MAX_STRENGTH  # a tip's bounds
from nanofab_cli.agent import kinds
from nanofab_cli.agent.options import MAX_OPTIONS
from nanofab_cli.files import write_atomically

if TYPE_CHECKING:  # the runner imports torch; reading a results file does not need it
    from nanofab_cli.benchmark.runner import RunRecord, VariantResult

SCHEMA = "nanofab.simulate/1"


class ResultsError(ValueError):
    """A results file that cannot be read; the message names the file and the problem."""


def episode_statistics(ns: Sequence[int | None]) -> dict[str, Any]:
    """Runs, successes, agent-failure probability and the distribution of n over the successful runs."""
    solved = np.array([n for n in ns if n is not None], dtype=float)
    runs = len(ns)
    stats: dict[str, Any] = {
        "runs": runs,
        "successes": int(len(solved)),
        "agent_failure_probability": (runs - len(solved)) / runs if runs else None,
        "median": None, "q1": None, "q3": None, "min": None, "max": None,
    }
    if len(solved):
        q1, median, q3 = np.percentile(solved, [25, 50, 75])
        stats.update(median=float(median), q1=float(q1), q3=float(q3), min=int(solved.min()), max=int(solved.max()))
    return stats


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in ("nanofab", "torch", "numpy", "click", "rich"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def results_document(results: list[VariantResult], settings: dict[str, Any]) -> dict[str, Any]:
    """Everything a later `report` needs, as plain JSON data."""
    return {
        "schema": SCHEMA,
        "settings": settings,
        "versions": package_versions(),
        "variants": [
            {
                "variant": r.variant,
                "agent_kind": kinds.of_variant(r.variant).name,  # the report draws the showcase by it
                "wall_time_s": round(r.wall_time_s, 3),
                "statistics": episode_statistics([run.n for run in r.runs]),
                "runs": [_run_document(run) for run in r.runs],
                "showcase": asdict(r.showcase),
            }
            for r in results
        ],
    }


def _run_document(run: RunRecord) -> dict[str, Any]:
    """A run's record as data; its tip changes only where the tips could change (so that a stationary run's is as before)."""
    document = asdict(run)
    if document["tip_changes"] is None:
        del document["tip_changes"]
    return document


def write_json_atomically(path: Path, document: dict[str, Any]) -> None:
    """The results file, never half-written."""
    write_atomically(path, json.dumps(document).encode())


def write_results_elsewhere(document: dict[str, Any], intended: Path) -> Path | None:
    """After `intended` could not be written: the results in a new file in $TMPDIR, else in the current folder.

    Returns the file's path, or None if neither could be written (the caller then prints them).
    """
    data = json.dumps(document).encode()
    for folder in (Path(tempfile.gettempdir()), Path.cwd()):
        try:
            fd, name = tempfile.mkstemp(prefix=f"nanofab-{Path(intended).stem}-", suffix=".json", dir=folder)
        except OSError:
            continue
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            return Path(name)
        except OSError:
            Path(name).unlink(missing_ok=True)
    return None


def read_results(path: Path) -> dict[str, Any]:
    """A results file written by `simulate`, checked once against what such a file may hold.

    Only a regular file of at most MAX_RESULTS_BYTES is read; every field the report uses is checked
    for its type and range (finite numbers, positions within MAX_POSITION_ANGSTROM, episode numbers
    within the run's episodes). Any problem is a ResultsError naming the file and the field.
    """
    path = Path(path)
    document = _parse(path, _read_regular_file(path))
    try:
        check_document(document)
    except _Invalid as exc:
        raise ResultsError(f"{path}: {exc}") from None
    return document


def _read_regular_file(path: Path) -> bytes:
    try:
        return read_regular_file(path, follow_links=True, max_bytes=MAX_RESULTS_BYTES)
    except OSError as exc:
        raise ResultsError(refusal(exc, path, "results file", "give the results file of `nanofab simulate --out`")) from None


def _parse(path: Path, data: bytes) -> Any:
    try:
        return json.loads(data.decode("utf-8"), parse_int=_bounded_int)
    except UnicodeDecodeError:
        raise ResultsError(f"{path}: not a results file (not UTF-8 text)") from None
    except RecursionError:
        raise ResultsError(f"{path}: not a results file (JSON nested too deeply)") from None
    except ValueError as exc:  # json.JSONDecodeError, and the integers refused by _bounded_int
        raise ResultsError(f"{path}: not a results file (not valid JSON: {str(exc)[:120]})") from None


def _bounded_int(text: str) -> int:
    if len(text) > 25:  # no field holds more; int() of a million digits takes seconds
        raise ValueError(f"an integer of {len(text)} digits")
    return int(text)


# -- what a results file may hold ----------------------------------------------------------------

MAX_RESULTS_BYTES = 256 * 2**20
"""A results file of 1,000 runs of all four variants is about 30 MB; 256 MB of JSON is several GB in memory."""

MAX_POSITION_ANGSTROM = 50.0
"""Tip positions relative to the start of the lift: every step climbs 0.1 Å and moves at most 0.3 Å sideways,
so a lift that succeeds at 14 Å has moved at most 42 Å."""

MAX_EPISODE_STEPS = 500
"""Steps of one episode (0.1 Å each, so 50 Å): a simulated episode ends within 140 steps."""

MAX_SNAPSHOTS = 20
"""Value-function snapshots of a showcase run; simulate keeps 6."""

MAX_WEIGHT = 1e6
"""Network weights of the value-function snapshots: trained weights are of order 1 to 100."""

MAX_DEPTH = 32
"""Nesting of the JSON structure: a results file is 7 levels deep; free-form settings may add a few."""

MAX_NAME_CHARS = 100

_SETTINGS = {  # field: (check, argument); fields other versions may add are left to themselves
    "runs": ("int", (1, None)), "agent": ("str", None), "trajectory": ("str?", None),
    "tip_strength": ("number", (0.0, 100.0)), "max_episodes": ("int", (1, None)), "seed": ("int", (0, 2**63 - 1)),
    "shards": ("int", (1, None)), "bounded_target": ("bool?", None),
    "turn_degrees": ("angle", (-MAX_ANGLE_DEGREES, MAX_ANGLE_DEGREES)), "mirror": ("bool", None),
    "bend_degrees": ("angle", (-MAX_ANGLE_DEGREES, MAX_ANGLE_DEGREES)), "steepness": ("number", (0.0, MAX_STEEPNESS)),
    "tips": ("str", None), "tip_ranges": ("str?", None), "agent_options": ("options", None),
}

_TIP_RECORD = {  # field of a run's tip in the population: (check, bounds)
    "turn_degrees": ("angle", (-MAX_ANGLE_DEGREES, MAX_ANGLE_DEGREES)), "mirror": ("bool", None),
    "bend_degrees": ("angle", (-MAX_ANGLE_DEGREES, MAX_ANGLE_DEGREES)), "steepness": ("number", (0.0, MAX_STEEPNESS)),
    "strength": ("number", (0.0, MAX_STRENGTH)), "redraws": ("int", (0, MAX_DRAWS)),
}


class _Invalid(Exception):
    """A field that a results file may not hold as it is; str() is 'field: problem'."""

    def __init__(self, where: str, problem: str):
        super().__init__(f"{where}: {problem}" if where else problem)


def _found(value: Any) -> str:
    text = json.dumps(value) if isinstance(value, (bool, int, float, str)) or value is None else type(value).__name__
    text = {"list": "a list", "dict": "an object"}.get(text, text)
    return text if len(text) <= 40 else text[:37] + "..."


def _object(value: Any, where: str, required: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _Invalid(where, f"must be an object, found {_found(value)}")
    missing = [key for key in required if key not in value]
    if missing:
        raise _Invalid(where, f"missing field{'s' if len(missing) > 1 else ''} {', '.join(map(repr, missing))}")
    return value


def _list(value: Any, where: str) -> list[Any]:
    if not isinstance(value, list):
        raise _Invalid(where, f"must be a list, found {_found(value)}")
    return value


def _integer(value: Any, where: str, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Invalid(where, f"must be a whole number, found {_found(value)}")
    if value < low or (high is not None and value > high):
        bounds = f"from {low} to {high}" if high is not None else f"of at least {low}"
        raise _Invalid(where, f"must be {bounds}, found {value}")
    return value


def _number(value: Any, where: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid(where, f"must be a number, found {_found(value)}")
    if not math.isfinite(value):
        raise _Invalid(where, f"must be a finite number, found {value}")
    if not low <= value <= high:
        raise _Invalid(where, f"must lie within [{low:g}, {high:g}], found {value:g}")
    return float(value)


def _points(value: Any, where: str, at_least: int = 0) -> None:
    points = _list(value, where)
    if len(points) < at_least:
        raise _Invalid(where, f"must hold at least {at_least} position(s)")
    for i, point in enumerate(points):
        _point(point, f"{where}[{i}]")


def _point(value: Any, where: str) -> None:
    if not isinstance(value, list) or len(value) != 3:
        raise _Invalid(where, f"must be a position [x, y, z] in Å, found {_found(value)}")
    for c in value:
        _number(c, where, -MAX_POSITION_ANGSTROM, MAX_POSITION_ANGSTROM)


def check_document(document: Any) -> None:
    """Raise _Invalid for the first field of a results document that a results file may not hold."""
    if not isinstance(document, dict) or document.get("schema") != SCHEMA:
        raise _Invalid("", f"not a nanofab simulate results file (expected schema {SCHEMA})")
    _object(document, "", ("variants",))
    _check_depth(document)
    settings = _object(document.get("settings", {}), "settings", ())
    _check_fields(settings, "settings", _SETTINGS)
    if "population" in document:
        _check_population(document["population"], "population")
    for key in ("versions",):
        if key in document:
            _object(document[key], key, ())
    if "wall_time_s" in document:
        _number(document["wall_time_s"], "wall_time_s", 0.0, 1e9)
    variants = _list(document["variants"], "variants")
    if not variants:
        raise _Invalid("variants", "the results file holds no variants")
    for i, variant in enumerate(variants):
        _check_variant(variant, f"variants[{i}]")


def _check_fields(fields: dict[str, Any], where: str, checks: dict[str, tuple[str, Any]]) -> None:
    """Each field of `checks` that `fields` holds, checked; other fields are left to themselves."""
    for key, (kind, bounds) in checks.items():
        if key not in fields or (kind in ("str?", "bool?") and fields[key] is None):
            continue
        value, at = fields[key], f"{where}.{key}"
        if kind == "int":
            _integer(value, at, *bounds)
        elif kind == "angle":
            _number(value, at, *bounds)
        elif kind == "number":
            if _number(value, at, *bounds) == 0.0:
                raise _Invalid(at, "must be positive, found 0")
        elif kind in ("bool", "bool?") and not isinstance(value, bool):
            raise _Invalid(at, f"must be true or false, found {_found(value)}")
        elif kind in ("str", "str?") and not isinstance(value, str):
            raise _Invalid(at, f"must be text, found {_found(value)}")
        elif kind == "options":
            _check_options(value, at)


def _check_options(options: Any, where: str) -> None:
    """The agents' settings by name (`simulate --agent-option`): at most MAX_OPTIONS names, each true, false or a
    finite number."""
    _object(options, where, ())
    if len(options) > MAX_OPTIONS:
        raise _Invalid(where, f"holds {len(options)} settings, more than {MAX_OPTIONS}")
    for name, value in options.items():
        if len(name) > MAX_NAME_CHARS:
            raise _Invalid(where, f"a setting's name is longer than {MAX_NAME_CHARS} characters")
        if isinstance(value, bool):
            continue
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise _Invalid(f"{where}.{name}", f"must be true, false or a finite number, found {_found(value)}")


def _check_population(population: Any, where: str) -> None:
    """The runs' own tips (`simulate --tips population`): each run's transforms, strength and refused draws."""
    _object(population, where, ("tips",))
    if "ranges" in population:
        _object(population["ranges"], f"{where}.ranges", ())
    runs = set()
    for i, tip in enumerate(_list(population["tips"], f"{where}.tips")):
        at = f"{where}.tips[{i}]"
        _object(tip, at, ("run", *_TIP_RECORD))
        if _integer(tip["run"], f"{at}.run", 0) in runs:
            raise _Invalid(f"{at}.run", f"run {tip['run']} has two tips")
        runs.add(tip["run"])
        _check_fields(tip, at, _TIP_RECORD)


def _check_depth(document: Any) -> None:
    stack = [(document, 1)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise _Invalid("", f"nested more than {MAX_DEPTH} levels deep")
        children = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
        stack.extend((child, depth + 1) for child in children)


def _check_variant(variant: Any, where: str) -> None:
    _object(variant, where, ("variant", "runs"))
    name = variant["variant"]
    if not isinstance(name, str) or not 0 < len(name) <= MAX_NAME_CHARS:
        raise _Invalid(f"{where}.variant", f"must be a name of 1 to {MAX_NAME_CHARS} characters, found {_found(name)}")
    if "wall_time_s" in variant:
        _number(variant["wall_time_s"], f"{where}.wall_time_s", 0.0, 1e9)
    if "statistics" in variant:
        _object(variant["statistics"], f"{where}.statistics", ())
    runs = _list(variant["runs"], f"{where}.runs")
    for i, run in enumerate(runs):
        _check_run(run, f"{where}.runs[{i}]")
    if variant.get("showcase") is not None:
        _check_showcase(variant["showcase"], f"{where}.showcase")


def _check_run(run: Any, where: str) -> None:
    _object(run, where, ("run", "n", "episode_lengths", "ruptures", "rupture_episodes"))
    _integer(run["run"], f"{where}.run", 0)
    lengths = _list(run["episode_lengths"], f"{where}.episode_lengths")
    for i, length in enumerate(lengths):
        _integer(length, f"{where}.episode_lengths[{i}]", 0, MAX_EPISODE_STEPS)
    if run["n"] is not None:
        _integer(run["n"], f"{where}.n", 1, len(lengths))
    _points(run["ruptures"], f"{where}.ruptures")
    episodes = _list(run["rupture_episodes"], f"{where}.rupture_episodes")
    if len(episodes) != len(run["ruptures"]):
        raise _Invalid(f"{where}.rupture_episodes",
                       f"{len(episodes)} episode numbers for {len(run['ruptures'])} rupture positions")
    for i, episode in enumerate(episodes):
        _integer(episode, f"{where}.rupture_episodes[{i}]", 1, len(lengths))
        if episode == run["n"]:
            raise _Invalid(f"{where}.rupture_episodes[{i}]", f"episode {episode} is the run's success")
    if len(set(episodes)) != len(episodes):
        raise _Invalid(f"{where}.rupture_episodes", "an episode ruptured twice")
    if run.get("success_trajectory") is not None:
        _points(run["success_trajectory"], f"{where}.success_trajectory", at_least=1)
    changes = run.get("tip_changes")
    for i, change in enumerate([] if changes is None else _list(changes, f"{where}.tip_changes")):
        _object(change, f"{where}.tip_changes[{i}]", ("episode",))
        _integer(change["episode"], f"{where}.tip_changes[{i}].episode", 2, max(len(lengths), 2))


def _check_showcase(showcase: Any, where: str) -> None:
    _object(showcase, where, ())
    if "run" in showcase:
        _integer(showcase["run"], f"{where}.run", 0)
    for i, trajectory in enumerate(_list(showcase.get("trajectories", []), f"{where}.trajectories")):
        _points(trajectory, f"{where}.trajectories[{i}]")
    widths = set()
    snapshots = _list(showcase.get("snapshots", []), f"{where}.snapshots")
    if len(snapshots) > MAX_SNAPSHOTS:
        raise _Invalid(f"{where}.snapshots", f"{len(snapshots)} snapshots, more than {MAX_SNAPSHOTS}")
    for i, snapshot in enumerate(snapshots):
        at = f"{where}.snapshots[{i}]"
        _object(snapshot, at, ("episode", "params"))
        _integer(snapshot["episode"], f"{at}.episode", 1)
        params = _list(snapshot["params"], f"{at}.params")
        if not params:
            raise _Invalid(f"{at}.params", "no network weights")
        for value in params:
            _number(value, f"{at}.params", -MAX_WEIGHT, MAX_WEIGHT)
        widths.add(len(params))
    if len(widths) > 1:
        raise _Invalid(f"{where}.snapshots", f"networks of different sizes ({', '.join(map(str, sorted(widths)))} weights)")
