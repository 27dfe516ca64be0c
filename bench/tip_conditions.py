"""Benchmark of agents on the conditions of a real experiment: the built-in tip, a population, tip changes, drift.

    .venv/bin/python bench/tip_conditions.py --out bench/out [--agent both] [--conditions builtin,population,changes,drift]
        [--agent-option NAME=VALUE ...]

Each condition is one `nanofab simulate` campaign (its runs in shards, in parallel on the machine's cores):

- builtin:    80 runs on the built-in corridor, seed 0 (the Fig. 2D benchmark, `make simulate`);
- population: 200 runs, each with its own tip of the population (`--tips population`), seed 1;
- changes:    the same 200 tips, and before each episode the apex changes with probability 0.02
              (`--tip-changes 0.02`);
- drift:      the same 200 tips, drifting at DRIFT_ANGSTROM_PER_STEP Å per step (`--drift`).

Every agent of `--agent` (repeatable) is run on each. The results files go to `--out` (one per condition and
agent, as `simulate --out` writes them, so `nanofab report` reads them); then the table is printed:
successes, P(agent failure), median n [Q1-Q3] and the wall time. With `--table-only` the table is printed from
the files already in `--out`. `--agent-option NAME=VALUE` (repeatable) sets an agent's setting for every run, as
`simulate --agent-option` does, so every `--agent` must take it (one kind of agent); the results files record it.
Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from nanofab_cli.benchmark import campaign
from nanofab_cli.benchmark.results import episode_statistics
from nanofab_cli.cli.params import named_setting

DRIFT_ANGSTROM_PER_STEP = 0.003
"""0.42 Å over a whole lift of 140 steps (README, "Tips that change and drift", says why this value)."""

CONDITIONS = {
    "builtin": dict(runs=80, seed=0),
    "population": dict(runs=200, seed=1, tips="population"),
    "changes": dict(runs=200, seed=1, tips="population", tip_changes=0.02),
    "drift": dict(runs=200, seed=1, tips="population", drift=DRIFT_ANGSTROM_PER_STEP),
}
WORDS = {
    "builtin": "built-in corridor, 80 runs",
    "population": "population, 200 runs (one tip each)",
    "changes": "population, --tip-changes 0.02",
    "drift": f"population, --drift {DRIFT_ANGSTROM_PER_STEP:g}",
}


def agent_options(given: list[str]) -> tuple[tuple[str, str], ...]:
    """`--agent-option` texts as NAME=VALUE pairs, as `simulate` reads them (`params.named_setting`), the values
    as text (the agent's kind types them); a ValueError names one that is not NAME=VALUE."""
    try:
        return tuple(named_setting(text) for text in given)
    except ValueError as exc:
        raise ValueError(f"--agent-option {exc}") from None


def settings_of(condition: str, agent: str, options: tuple[tuple[str, str], ...] = ()) -> campaign.SimulateSettings:
    """The campaign of one condition and agent; a ValueError says what is wrong with the agent or its options."""
    return campaign.SimulateSettings(agent=agent, agent_options=options, **CONDITIONS[condition])


def run_condition(condition: str, agent: str, out: Path, options: tuple[tuple[str, str], ...] = (),
                  settings: campaign.SimulateSettings | None = None) -> Path:
    """One campaign, its results written to `out`; `settings` are its settings if they were built already."""
    settings = settings or settings_of(condition, agent, options)
    settings.check_capacity()
    started = time.perf_counter()
    tips = campaign.campaign_tips(settings)
    drawn = time.perf_counter() - started
    outcome = campaign.run(settings, tips)
    path = out / f"{condition}-{agent}.json"
    outcome.save(path)
    print(f"{condition} ({agent}): {time.perf_counter() - started:.0f} s, of which {drawn:.0f} s drawing the tips "
          f"-> {path}", flush=True)
    return path


def table(out: Path, conditions: list[str], agents: list[str]) -> str:
    lines = ["| condition | agent | successes | P(agent failure) | median n [Q1-Q3] | wall time |",
             "|---|---|---|---|---|---|"]
    for condition in conditions:
        for agent in agents:
            path = out / f"{condition}-{agent}.json"
            if not path.exists():
                lines.append(f"| {WORDS[condition]} | {agent} | (not run) | | | |")
                continue
            document = json.loads(path.read_text())
            (variant,) = [v for v in document["variants"] if v["variant"] == agent]
            stats = episode_statistics([run["n"] for run in variant["runs"]])
            median = "-" if stats["median"] is None else f"{stats['median']:g} [{stats['q1']:g}-{stats['q3']:g}]"
            lines.append(f"| {WORDS[condition]} | {agent} | {stats['successes']}/{stats['runs']} | "
                         f"{stats['agent_failure_probability']:.3f} | {median} | {document['wall_time_s']:.0f} s |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="Folder of the results files.")
    parser.add_argument("--agent", action="append", help="An agent variant (repeatable); default: both.")
    parser.add_argument("--conditions", default=",".join(CONDITIONS), help="Comma-separated, of: " + ", ".join(CONDITIONS))
    parser.add_argument("--table-only", action="store_true", help="Print the table of the files already in --out.")
    parser.add_argument("--agent-option", action="append", default=[], metavar="NAME=VALUE",
                        help="A setting of the agents for every run (repeatable), as simulate --agent-option.")
    args = parser.parse_args()
    agents = args.agent or ["both"]
    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown:
        parser.error(f"unknown condition(s) {', '.join(unknown)}; choose from {', '.join(CONDITIONS)}")
    try:  # every campaign's settings checked before the first one runs
        options = agent_options(args.agent_option)
        campaigns = {(condition, agent): settings_of(condition, agent, options)
                     for condition in conditions for agent in agents}
    except ValueError as exc:
        parser.error(str(exc))
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.table_only:
        for (condition, agent), settings in campaigns.items():
            run_condition(condition, agent, args.out, options, settings)
    print(table(args.out, conditions, agents))


if __name__ == "__main__":
    main()
