"""The results file of `simulate` and the statistics of Fig. 2D as a table."""

from __future__ import annotations

import json
import platform
from dataclasses import asdict
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from nanofab_cli.files import write_atomically

if TYPE_CHECKING:  # the runner imports torch; reading a results file does not need it
    from nanofab_cli.simulation.runner import VariantResult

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
                "wall_time_s": round(r.wall_time_s, 3),
                "statistics": episode_statistics([run.n for run in r.runs]),
                "runs": [asdict(run) for run in r.runs],
                "showcase": asdict(r.showcase),
            }
            for r in results
        ],
    }


def write_json_atomically(path: Path, document: dict[str, Any]) -> None:
    """The results file, never half-written."""
    write_atomically(path, json.dumps(document).encode())


def read_results(path: Path) -> dict[str, Any]:
    """A results file written by `simulate`, checked for its schema."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except FileNotFoundError:
        raise ResultsError(f"{path}: no such results file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultsError(f"{path}: not a readable results file ({exc.__class__.__name__})") from None
    if not isinstance(document, dict) or document.get("schema") != SCHEMA:
        raise ResultsError(f"{path}: not a nanofab simulate results file (expected schema {SCHEMA})")
    return document
