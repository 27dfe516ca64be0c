"""Adapters from the places results are kept to the report's groups of experiments.

`from_results_file` reads a `simulate` results file (schema nanofab.simulate/1): one group per
variant, in the paper's order. Real tips plug in beside it: `from_tips` is to turn each tip's
episode log records into one `Group` each (`nanofab_cli.report.tips`), ending, like
`from_results_file`, in `report_statistics(..., group_label="tip")`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from nanofab_cli.agent import kinds
from nanofab_cli.report.groups import (
    Episode, Experiment, Group, ReportError, ReportStatistics, ShowcaseSnapshots, ValueSnapshot, report_statistics,
    trajectories_plane,
)
from nanofab_cli.benchmark.results import ResultsError, read_results
from nanofab_cli.report.classes import tip_class_table

# The agent's lattice step in z (nanofab_cli.agent.lattice.Z_STEP_ANGSTROM); not imported from there
# because lattice.py loads torch, which a table or JSON report does not need.
Z_STEP_ANGSTROM = 0.1

PAPER_ORDER = kinds.VARIANTS
"""The order of the agent variants: every kind's, Fig. 2D's four first; unknown variants follow in the file's order."""


def load(results: Path | None = None, tips: Sequence[str] = (), profiles_root: Path = Path("profiles")) -> ReportStatistics:
    """The report's statistics from a results file or from the profiles of real tips (exactly one of them)."""
    if results is not None and tips:
        raise ReportError("give either a results file or tips, not both")
    if results is None and not tips:
        raise ReportError("nothing to report: give a results file of `nanofab simulate`, or --tip/--tips")
    if tips:
        from nanofab_cli.report.tips import from_tips

        return from_tips(tips, profiles_root)
    return from_results_file(results)


def resolve(arguments: Sequence[str], tip: str | None = None, tips: bool = False) -> tuple[Path | None, tuple[str, ...]]:
    """The command line's sources: `RESULTS.json`, `--tip D`, or `--tips D E F` (the arguments are tip names)."""
    if tips:
        if tip is not None:
            raise ReportError("give --tip D or --tips D E F, not both")
        if not arguments:
            raise ReportError("--tips needs the names of the tips: --tips D E F")
        return None, tuple(arguments)
    if tip is not None:
        if arguments:
            raise ReportError("give either a results file or tips, not both")
        return None, (tip,)
    if len(arguments) > 1:
        raise ReportError(f"one results file at a time, got {len(arguments)}; for several tips use --tips")
    return (Path(arguments[0]) if arguments else None), ()


def from_results_file(path: Path) -> ReportStatistics:
    """One group per simulated variant, with the first variant's showcase run for the value figure."""
    try:
        document = read_results(path)
    except ResultsError as exc:
        raise ReportError(str(exc)) from None
    # read_results has checked every field used here, so what remains are the statistics' own refusals.
    try:
        groups, showcase = simulate_groups(document)
        stats = report_statistics(groups, str(path), showcase, document.get("settings") or {})
        stats.population = document.get("population")
        stats.tip_classes, notes = tip_class_table(document, None if stats.population else _single_tip_words(stats.settings))
        stats.notes.extend(notes)
        return stats
    except ReportError as exc:
        raise ReportError(f"{path}: {exc}") from None


def _single_tip_words(settings: dict[str, Any]) -> str | None:
    """The single tip of a results file's settings in words (`SimulatedTip.describe`), None if it cannot be made."""
    from nanofab_cli.report.corridor import tip_of_results

    tip, _, _ = tip_of_results(settings)
    return None if tip is None else tip.describe()


def simulate_groups(document: dict[str, Any]) -> tuple[list[Group], ShowcaseSnapshots | None]:
    """Groups in the paper's order from a simulate document, and the value showcase of the first one with snapshots."""
    variants = sorted(
        document["variants"],
        key=lambda v: PAPER_ORDER.index(v["variant"]) if v["variant"] in PAPER_ORDER else len(PAPER_ORDER),
    )
    if not variants:
        raise ReportError("the results file holds no variants")
    limit = (document.get("settings") or {}).get("max_episodes")
    groups = [Group(v["variant"], tuple(_experiment(run) for run in v["runs"]), limit) for v in variants]
    options = (document.get("settings") or {}).get("agent_options") or {}
    showcase = next((s for s in (_showcase(v, options) for v in variants) if s is not None), None)
    return groups, showcase


def _experiment(run: dict[str, Any]) -> Experiment:
    lengths = [int(length) for length in run["episode_lengths"]]
    ruptures = {int(e): tuple(float(c) for c in p) for e, p in zip(run["rupture_episodes"], run["ruptures"], strict=True)}
    n = run["n"]
    if any(not 1 <= e <= len(lengths) for e in ruptures) or (n is not None and not 1 <= n <= len(lengths)):
        raise ReportError(f"run {run['run']}: an episode number outside its {len(lengths)} episodes")
    episodes = []
    for number, length in enumerate(lengths, start=1):
        trajectory = None
        if number == n:
            outcome = "success"
            if run.get("success_trajectory") is not None:
                trajectory = np.asarray(run["success_trajectory"], dtype=float).reshape(-1, 3)
        elif number in ruptures:
            outcome = "rupture"
        else:
            outcome = "limit"
        episodes.append(
            Episode(
                number,
                outcome,
                max_z_angstrom=length * Z_STEP_ANGSTROM,
                final_position=ruptures.get(number, None if trajectory is None else tuple(trajectory[-1])),
                trajectory=trajectory,
            )
        )
    return Experiment(name=f"run {run['run']}", n=n, episodes=tuple(episodes))


def variant_kind(variant: dict[str, Any]) -> str:
    """The agent kind of a results file's variant: the one it names (agent_kind), else the kind its name
    implies (the Q-agent's for every file written before kinds were recorded)."""
    kind = variant.get("agent_kind")
    if kind is None:
        return kinds.implied_kind(variant["variant"])
    if not isinstance(kind, str) or not 0 < len(kind) <= 100:
        raise ReportError(f"variant {variant['variant']}: agent_kind must be the name of a kind of agent, "
                          f"found {str(kind)[:40]!r}")
    return kind


def _showcase(variant: dict[str, Any], options: dict[str, Any]) -> ShowcaseSnapshots | None:
    """The variant's showcase run and its snapshots, with the campaign's agent options (`simulate --agent-option`)."""
    show = variant.get("showcase") or {}
    snapshots = show.get("snapshots") or []
    if not snapshots:
        return None
    kind = variant_kind(variant)
    if kind == kinds.CORRIDOR_PLANNER.name:  # its figure takes some of them: refused here, where the file is named
        from nanofab_cli.report.belief import belief_settings

        try:
            belief_settings(options)
        except ReportError as exc:
            raise ReportError(f"settings.agent_options: {exc}") from None
    run_id = show.get("run", 0)
    record = next((r for r in variant["runs"] if r["run"] == run_id), None)
    ruptures = {} if record is None else dict(zip(record["rupture_episodes"], record["ruptures"]))
    trajectories = show.get("trajectories") or []
    items = []
    for snap in snapshots:
        k = int(snap["episode"])
        trajectory = np.asarray(trajectories[k - 1], dtype=float).reshape(-1, 3) if k <= len(trajectories) else None
        rupture = ruptures.get(k)
        items.append(ValueSnapshot(k, tuple(float(p) for p in snap["params"]), trajectory,
                                   None if rupture is None else tuple(float(c) for c in rupture)))
    # The plane of all the run's kept paths: the early episodes' are short and lean any way, its success's does not.
    plane = trajectories_plane([*trajectories, record.get("success_trajectory") if record else None])
    return ShowcaseSnapshots(variant["variant"], f"run {run_id}", tuple(items), direction_xy=plane, kind=kind,
                             settings=tuple(sorted(options.items())))
