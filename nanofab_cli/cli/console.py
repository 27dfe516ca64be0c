"""The only rich Console of the application, and the renderers the commands share."""

from __future__ import annotations

import re
import sys
from typing import Any, Sequence

from rich.console import Console
from rich.table import Table
from rich.text import Text

console = Console(highlight=False)
error_console = Console(stderr=True, highlight=False)

# C0 controls but tab (ESC starts terminal sequences, CR and BS overwrite, LF breaks a line), DEL, the C1
# controls (0x9b is a one-byte CSI to some terminals), and lone surrogates, which no terminal can be sent.
_UNPRINTABLE = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\ud800-\udfff]")


def plain(value: Any) -> str:
    """Text from a user, a file or an instrument, made safe for the terminal: each control character as its escape.

    `\x1b[31m` shows as the six characters `\x1b[31m`, not as red; a newline as `\n`, so that one
    message stays one line. Rich markup is not touched here: print the result with markup=False, or
    as `cell(...)`.
    """
    return _UNPRINTABLE.sub(lambda m: m.group().encode("unicode_escape", "backslashreplace").decode("ascii"), str(value))


def cell(value: Any) -> Text:
    """User or file text for a table cell, a title or a header: never read as markup, control characters escaped."""
    return Text(plain(value))


def say(message: Any) -> None:
    """One line of text that may hold paths, names or notes: printed as it is, never as markup, never wrapped."""
    console.print(plain(message), markup=False, soft_wrap=True)


def fail(message: str, code: int = 2) -> None:
    """One clear line on stderr and a non-zero exit, no traceback.

    A message of several problems (a station file's StationError lists one per line) is joined with '; '.
    """
    problems = [line.strip() for line in str(message).splitlines() if line.strip()]
    error_console.print(f"nanofab: error: {plain('; '.join(problems))}", markup=False, soft_wrap=True)
    sys.exit(code)


def _n(value: Any, digits: int = 1) -> str:
    if value is None:
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def variant_table(rows: Sequence[tuple[str, dict[str, Any], float | None]], title: str) -> Table:
    """Fig. 2D as a table: one row per variant (name, episode statistics, wall time)."""
    table = Table(title=cell(title))
    for column in ("agent", "runs", "successes", "P(agent failure)", "median n [Q1-Q3]", "min", "max", "wall time"):
        table.add_column(column, justify="left" if column == "agent" else "right", no_wrap=column == "agent")
    for name, stats, wall in rows:
        median = "-" if stats["median"] is None else f"{stats['median']:.1f} [{stats['q1']:.1f}-{stats['q3']:.1f}]"
        table.add_row(
            cell(name),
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


_MARKS = {"rupture": "[red]x[/red]", "success": "[green]o[/green]"}


class LiftDisplay:
    """The operator's live view of a lift; one line per episode when there is no terminal."""

    def __init__(self, tip: str, max_episodes: int, live: bool):
        import time

        self.tip, self.max_episodes, self.live_mode = tip, max_episodes, live
        self.started = time.monotonic()
        self._clock = time.monotonic
        self.state, self.step = "approach", {}
        self.outcomes: list[str] = []
        self.rupture_heights: list[float] = []
        self._live = None

    def __enter__(self):
        if self.live_mode:
            from rich.live import Live

            self._live = Live(self._render(), console=console, refresh_per_second=8, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc):
        if self._live is not None:
            self._live.update(self._render())
            self._live.__exit__(*exc)

    def update(self, event) -> None:
        self.state = event.state.value
        if event.kind == "step":
            self.step = event.data
        elif event.kind == "episode":
            record = event.data["record"]
            self.outcomes.append(record["outcome"])
            if record["outcome"] == "rupture":
                self.rupture_heights.append(record["final_position"][2])
            if not self.live_mode:
                console.print(
                    f"experiment {record['experiment']} episode {record['episode']}: {record['outcome']} after "
                    f"{record['steps']} steps at z = {record['final_position'][2]:.1f} Å", markup=False)
        elif event.kind == "message":
            console.print(plain(event.data["text"]), markup=False)
        if self._live is not None:
            self._live.update(self._render())

    def _render(self):
        from rich.panel import Panel

        s = self.step
        position = s.get("position", (0.0, 0.0, 0.0))
        grid = Table.grid(padding=(0, 2))
        grid.add_column(justify="right", style="bold")
        grid.add_column()
        grid.add_row("tip", cell(self.tip))
        grid.add_row("experiment / episode", f"{s.get('experiment', '-')} / {s.get('episode', '-')} of {self.max_episodes}")
        grid.add_row("state", cell(self.state))
        grid.add_row("step", str(s.get("step", 0)))
        grid.add_row("(x, y, z)", "({:+.2f}, {:+.2f}, {:+.2f}) Å".format(*position))
        grid.add_row("current", f"{s['current']:.3e} A" if "current" in s else "-")
        grid.add_row("outcomes", " ".join(_MARKS.get(o, "?") for o in self.outcomes[-60:]) or "-")
        heights = ", ".join(f"{z:.1f}" for z in self.rupture_heights[-12:])
        grid.add_row("rupture heights", f"{heights} Å" if heights else "-")
        grid.add_row("elapsed", f"{self._clock() - self.started:.0f} s")
        return Panel(grid, title="nanofab lift", expand=False)


def lift_summary_table(summary) -> Table:
    table = Table(title=cell(f"tip {summary.tip}, experiment {summary.experiment}"))
    for column in ("outcome", "episodes", "ruptures", "rupture heights (Å)", "note"):
        table.add_column(column)
    heights = [r["final_position"][2] for r in summary.episode_records if r["outcome"] == "rupture"]
    label = {"success": "success", "limit": "agent failure (episode limit)", "stopped": "stopped"}[summary.outcome]
    table.add_row(label, str(summary.episodes), str(len(heights)),
                  ", ".join(f"{z:.1f}" for z in heights[-15:]) or "-", cell(summary.reason or "-"))
    return table


def report_table(rows: Sequence[tuple[str, dict[str, Any]]], title: str, group_label: str = "agent variant") -> Table:
    """Per group (variant or tip): experiments, successes, agent failures and median n [Q1-Q3]."""
    table = Table(title=cell(title))
    table.add_column(cell(group_label), no_wrap=True)
    for column in ("experiments", "successes", "agent failures"):
        table.add_column(column, justify="right")
    table.add_column("median n [Q1-Q3]", justify="right", no_wrap=True)
    for name, stats in rows:
        median = "-" if stats["median"] is None else f"{stats['median']:.1f} [{stats['q1']:.1f}-{stats['q3']:.1f}]"
        probability = stats["agent_failure_probability"]
        failures = str(stats["agent_failures"]) + ("" if probability is None else f" ({100 * probability:.0f} %)")
        table.add_row(cell(name), str(stats["experiments"]), str(stats["successes"]), failures, median)
    return table


def tip_class_table(table: dict[str, Any], title: str) -> Table:
    """Per tip class and agent variant (report/classes.py): runs, successes, P(agent failure), median n [Q1-Q3]."""
    single = table.get("tip")  # a single tip: every run's, named in the title
    out = Table(title=cell(f"{title}: {single}" if single else title), caption=cell(table.get("overlap") or ""))
    out.add_column("tip class")
    out.add_column("agent variant", no_wrap=True)
    for column in ("runs", "successes", "P(agent failure)"):
        out.add_column(column, justify="right")
    out.add_column("median n [Q1-Q3]", justify="right", no_wrap=True)
    shown = None
    for row in table["rows"]:
        median = "-" if row["median"] is None else f"{row['median']:.1f} [{row['q1']:.1f}-{row['q3']:.1f}]"
        probability = row["agent_failure_probability"]
        name = "" if row["tip_class"] == shown else row["tip_class"]  # a class's name on its first row only
        shown = row["tip_class"]
        out.add_row(cell(name), cell(row["variant"]), str(row["experiments"]), str(row["successes"]),
                    "-" if probability is None else f"{probability:.3f}", median)
    return out


def calibration_table(tip: str, report) -> Table:
    c = report.calibration
    table = Table(title=cell(f"calibration of tip {tip}"))
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("bonded current at the origin", f"{c.baseline_current_amps:.4g} A")
    table.add_row("noise (relative std.)", f"{c.noise_fraction:.1%}")
    table.add_row("rupture threshold (drop factor)", f"{c.rupture_factor:.3g}")
    table.add_row("success height", f"{c.success_height_angstrom:g} Å")
    table.add_row("setpoint read-back error", f"{report.readback_error_angstrom:.2g} Å")
    table.add_row("readings", str(report.readings))
    table.add_row("instruments", cell(report.description))
    table.add_row("measured", cell(c.measured_at or "-"))
    return table


def experiments_table(tip: str, memory) -> Table:
    from nanofab_cli.deposit import experiment_state

    table = Table(title=cell(f"experiments of tip {tip}"))
    for column in ("experiment", "state", "n", "started", "ended", "note"):
        table.add_column(column)
    for e in memory.experiments:
        note = (e.get("confirmation") or {}).get("note") or ""
        table.add_row(*(cell(v) for v in (e["number"], experiment_state(e), "-" if e.get("n") is None else e["n"],
                                          e.get("started") or "-", e.get("ended") or "-", note)))
    return table


def confirmation_table(states: dict[str, dict[str, int]]) -> Table:
    """How many experiments of each tip are in each confirmation state (a row per state, a column per tip)."""
    rows = ("confirmed", "unconfirmed", "rejected", "excluded", "agent failure", "running", "abandoned")
    table = Table(title="experiments by confirmation state")
    table.add_column("state", no_wrap=True)
    for tip in states:
        table.add_column(cell(tip), justify="right")
    for row in rows:
        table.add_row(row, *(str(counts.get(row, 0)) for counts in states.values()))
    return table
