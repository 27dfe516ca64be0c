"""Building the report (the `report` command's work): a source in, statistics out, and the figures written to a folder on request."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Sequence

from nanofab_cli.agent import kinds
from nanofab_cli.files import unwritable_reason
from nanofab_cli.report.groups import ReportError, ReportStatistics, ShowcaseSnapshots
from nanofab_cli.report.sources import load, resolve

FIGURE_NAMES = {
    "episodes": "fig2d_episodes.png",
    "rupture_probability": "rupture_probability.png",
    "value_function": "value_function.png",
    "hold_probability": "hold_probability.png",
    "crossing_density": "crossing_density_z2.png",
    "early_ruptures": "early_ruptures.png",
    "corridor": "corridor.png",
}


def _value_function(showcase: ShowcaseSnapshots):
    """Fig. 2C: the Q-agent's state value V on the trajectory's plane after each snapshot episode."""
    from nanofab_cli.report import maps
    from nanofab_cli.report.value import value_plane  # torch: only when this figure is drawn

    return maps.value_figure(value_plane(showcase))


def _hold_probability(showcase: ShowcaseSnapshots):
    """The corridor planner's belief: the chance the bond holds in the corridor it drew, on the same plane."""
    from nanofab_cli.report import maps
    from nanofab_cli.report.belief import hold_plane

    return maps.value_figure(hold_plane(showcase))


SNAPSHOT_FIGURES: dict[str, Callable[[ShowcaseSnapshots], Any]] = {"value_function": _value_function,
                                                                   "hold_probability": _hold_probability}
"""The figures of an agent's snapshots, by the name its kind gives (kinds.AgentKind.figure; a FIGURE_NAMES key)."""


def snapshot_figure(showcase: ShowcaseSnapshots) -> tuple[str | None, str | None]:
    """The figure (a FIGURE_NAMES key) that draws the showcase's snapshots, chosen by its agent's kind;
    or None and a note saying why none is drawn."""
    try:
        kind = kinds.get(showcase.kind)
    except kinds.UnknownKindError as exc:
        return None, f"{showcase.group}: the snapshots of its agent are not drawn: {exc}"
    if kind.figure not in SNAPSHOT_FIGURES or kind.figure not in FIGURE_NAMES:
        return None, f"{showcase.group}: agents of kind {kind.name} have no figure of their snapshots; none is drawn"
    return kind.figure, None


def check_out_dir(out_dir: Path) -> None:
    """Refuse, before any work, a figure folder that cannot be created or written."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReportError(f"{out_dir}: exists and is not a folder")
    reason = unwritable_reason(out_dir / "figure.png")
    if reason:
        raise ReportError(f"{out_dir}: {reason}")


def write_figures(stats: ReportStatistics, out_dir: Path) -> list[Path]:
    """Draw every figure the statistics allow into out_dir; the agent's figure (V for the Q-agent) needs a
    showcase with saved snapshots and a kind that has one (else a note in stats.notes says so)."""
    # matplotlib (and torch, for V) only when figures are asked for.
    from nanofab_cli.report import corridor, figures, maps

    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"{out_dir}: cannot create the folder ({exc.strerror or exc.__class__.__name__})") from None
    drawn = {
        "episodes": lambda: figures.episodes_figure(stats.groups, stats.group_label),
        "rupture_probability": lambda: figures.rupture_probability_figure(stats.groups),
        "crossing_density": lambda: maps.crossing_density_figure(stats.groups),
        "early_ruptures": lambda: maps.early_ruptures_figure(stats.groups),
    }
    if stats.group_label == "agent variant":  # a simulate results file: its settings describe the tip
        tip, what, note = corridor.tip_of_results(stats.settings, stats.population)
        if tip is not None:
            drawn["corridor"] = lambda: corridor.corridor_figure(corridor.corridor_sections(tip),
                                                                 f"The corridor of {what}: {tip.describe()}")
        else:
            stats.notes.append(note)
    if stats.showcase is not None:
        figure, note = snapshot_figure(stats.showcase)
        if figure is not None:
            drawn[figure] = lambda: SNAPSHOT_FIGURES[figure](stats.showcase)
        else:
            stats.notes.append(note)
    written = []
    for key, name in FIGURE_NAMES.items():
        if key not in drawn:
            continue
        try:
            written.append(figures.save(drawn[key](), out_dir / name))
        except OSError as exc:
            raise ReportError(f"{out_dir / name}: cannot be written ({exc.strerror or exc.__class__.__name__})") from None
    return written


def run(
    arguments: Sequence[str], tip: str | None = None, tips: bool = False, out_dir: Path | None = None,
    profiles_root: Path = Path("profiles"),
) -> tuple[ReportStatistics, list[Path]]:
    """Statistics of a results file (or of tips), and the paths of the figures if out_dir is given."""
    results, tip_names = resolve(arguments, tip, tips)
    if out_dir is not None:
        check_out_dir(out_dir)
    stats = load(results, tip_names, profiles_root)
    return stats, ([] if out_dir is None else write_figures(stats, out_dir))


def table_rows(stats: ReportStatistics) -> list[tuple[str, dict[str, Any]]]:
    """(group name, n statistics) per group, for the terminal table."""
    return [(g.name, g.summary) for g in stats.groups]


def as_json(stats: ReportStatistics, figures: Sequence[Path] = ()) -> str:
    """The statistics (and the figures' paths) as strict JSON: a NaN or an infinity becomes null."""
    return json.dumps(_finite({**stats.as_dict(), "figures": [str(p) for p in figures]}), allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    return value
