"""The only rich Console of the application, and the renderers the commands share."""

from __future__ import annotations

import sys
from typing import Any, Sequence

from rich.console import Console
from rich.table import Table

console = Console(highlight=False)
error_console = Console(stderr=True, highlight=False)


def fail(message: str, code: int = 2) -> None:
    """One clear line on stderr and a non-zero exit, no traceback."""
    error_console.print(f"nanofab: error: {message}", markup=False, soft_wrap=True)
    sys.exit(code)


def _n(value: Any, digits: int = 1) -> str:
    if value is None:
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def variant_table(rows: Sequence[tuple[str, dict[str, Any], float | None]], title: str) -> Table:
    """Fig. 2D as a table: one row per variant (name, episode statistics, wall time)."""
    table = Table(title=title)
    for column in ("agent", "runs", "successes", "P(agent failure)", "median n [Q1-Q3]", "min", "max", "wall time"):
        table.add_column(column, justify="left" if column == "agent" else "right")
    for name, stats, wall in rows:
        median = "-" if stats["median"] is None else f"{stats['median']:.1f} [{stats['q1']:.1f}-{stats['q3']:.1f}]"
        table.add_row(
            name,
            str(stats["runs"]),
            str(stats["successes"]),
            _n(stats["agent_failure_probability"], 3),
            median,
            _n(stats["min"]),
            _n(stats["max"]),
            "-" if wall is None else f"{wall:.1f} s",
        )
    return table


class SimulationProgress:
    """A rich progress bar per variant: runs finished, successes so far, current episode, elapsed."""

    def __init__(self, variants: Sequence[str], runs: int):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self._progress = Progress(
            TextColumn("{task.description:>18}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("runs finished · {task.fields[successes]} successes · episode {task.fields[episode]}"),
            TimeElapsedColumn(),
            console=console,
            transient=False,
        )
        self._tasks = {v: self._progress.add_task(v, total=runs, successes=0, episode=0, start=False) for v in variants}

    def __enter__(self):
        self._progress.__enter__()
        return self.update

    def __exit__(self, *exc):
        return self._progress.__exit__(*exc)

    def update(self, p) -> None:
        task = self._tasks[p.variant]
        self._progress.start_task(task)
        self._progress.update(task, completed=p.finished, successes=p.successes, episode=p.episode)
