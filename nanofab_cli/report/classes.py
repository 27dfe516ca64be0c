"""The report's table of results by tip class (`drivers/simulated/tip_classes.py`): per class and agent variant,
runs, successes, P(agent failure) and median n [Q1-Q3].

For a population results file each run counts in every class its tip belongs to (the classes overlap: a
run of a tip turned and weak is in both rows), and in "plain" if in none; a class no run's tip belongs to
has no row. A run is classed by the tip it was drawn (`population.tips[]`). For a single-tip results file
every run lifted with the same tip: the table names it (`tip`), and its one row per variant names its classes.
Pure functions of the results document's data; the adapter (`sources.py`) calls `tip_class_table`.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from drivers.simulated import tip_classes
from nanofab_cli.report import statistics as st

OVERLAP_NOTE = ("a run counts in every class its tip belongs to (the classes overlap), "
                "in plain if in none")


def population_rows(tips: Mapping[int, Mapping[str, Any]], ns: Mapping[str, Mapping[int, int | None]]
                    ) -> list[dict[str, Any]]:
    """Per class (tip_classes.CLASS_NAMES order) and variant (`ns`' order): the n statistics of the runs whose
    tip is in the class. `tips` are the runs' tip records by run; `ns` each variant's n by run (None: failed).
    A run without a tip record is left out."""
    classes = {run: tip_classes.classes_of(record) for run, record in tips.items()}
    rows = []
    for name in tip_classes.CLASS_NAMES:
        members = [run for run, of in classes.items() if name in of]
        if not members:
            continue
        for variant, by_run in ns.items():
            runs = [run for run in members if run in by_run]
            rows.append({"tip_class": name, "variant": variant, **st.n_statistics([by_run[run] for run in runs])})
    return rows


def single_tip_rows(factors: Mapping[str, Any], ns: Mapping[str, Sequence[int | None]]) -> list[dict[str, Any]]:
    """One row per variant for runs that all lifted with one tip, named by the tip's classes ("turned, weak")."""
    name = ", ".join(tip_classes.classes_of(factors))
    return [{"tip_class": name, "variant": variant, **st.n_statistics(list(values))} for variant, values in ns.items()]


def tip_class_table(document: Mapping[str, Any], single_tip_description: str | None = None
                    ) -> tuple[dict[str, Any], list[str]]:
    """The table by tip class of a (checked) simulate results document, and notes on runs it could not class.

    `single_tip_description` names a single-tip file's tip (`SimulatedTip.describe`)."""
    ns = {v["variant"]: {int(run["run"]): run["n"] for run in v["runs"]} for v in document["variants"]}
    population = document.get("population")
    notes: list[str] = []
    if population:
        tips = {int(t["run"]): t for t in population["tips"]}
        unclassed = sorted({run for by_run in ns.values() for run in by_run} - set(tips))
        if unclassed:
            notes.append(f"tip classes: {len(unclassed)} run(s) have no recorded tip and are in no class "
                         f"(first: run {unclassed[0]})")
        rows = population_rows(tips, ns)
        kind = "population"
    else:
        settings = document.get("settings") or {}
        rows = single_tip_rows(tip_classes.factors_of(settings),
                               {variant: list(by_run.values()) for variant, by_run in ns.items()})
        kind = "single tip"
    table: dict[str, Any] = {"tips": kind, "thresholds": tip_classes.describe_thresholds(), "rows": rows}
    if kind == "population":
        table["overlap"] = OVERLAP_NOTE
    else:
        table["tip"] = single_tip_description or "the tip of the settings"
    return table, notes
