"""The report's adapter for real tips: each tip's profile becomes one group of experiments.

Statistics count only finished experiments that are evidence about the agent: an experiment whose tip
apex changed (deposit-check --tip-changed) is excluded, a rejected success (no vacancy) is not
counted as a success, and an experiment still running or abandoned is left out.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from nanofab_cli.agent import kinds
from nanofab_cli.deposit import experiment_state
from nanofab_cli.report.groups import (
    Episode, Experiment, Group, ReportError, ReportStatistics, ShowcaseSnapshots, ValueSnapshot, report_statistics,
    trajectories_plane,
)
from nanofab_cli.profile_schema import SNAPSHOT_FIELD
from nanofab_cli.store import ProfileError, TipStore

COUNTED_STATES = ("confirmed", "unconfirmed", "rejected", "agent failure")


def _episode(record: dict[str, Any]) -> Episode:
    trajectory = record.get("trajectory")
    trajectory = None if trajectory is None else np.asarray(trajectory, dtype=float).reshape(-1, 3)
    final = record.get("final_position")
    max_z = float(trajectory[:, 2].max()) if trajectory is not None and len(trajectory) else float(final[2])
    return Episode(int(record["episode"]), record["outcome"], max_z_angstrom=max_z,
                   final_position=None if final is None else tuple(float(c) for c in final), trajectory=trajectory)


def tip_group(tip: str, experiments: list[dict[str, Any]], episodes: list[dict[str, Any]]) -> tuple[Group, Counter]:
    """One tip's counted experiments as a Group, and how many experiments are in each state."""
    states = Counter(experiment_state(e) for e in experiments)
    counted = []
    for experiment in experiments:
        state = experiment_state(experiment)
        if state not in COUNTED_STATES:
            continue
        records = sorted((r for r in episodes if r["experiment"] == experiment["number"]), key=lambda r: r["episode"])
        n = experiment.get("n") if state in ("confirmed", "unconfirmed") else None
        counted.append(Experiment(f"{tip}/{experiment['number']}", n, tuple(_episode(r) for r in records)))
    return Group(tip, tuple(counted)), states


def tip_showcase(tip: str, experiments: list[dict[str, Any]], episodes: list[dict[str, Any]],
                 kind: str = kinds.DEFAULT_KIND, settings: Any = None) -> ShowcaseSnapshots | None:
    """The snapshots of the agent (of kind `kind`, with its saved `settings` by name, if a mapping) in the tip's
    latest counted experiment that has them."""
    for experiment in reversed(experiments):
        if experiment_state(experiment) not in COUNTED_STATES:
            continue
        records = [r for r in episodes if r["experiment"] == experiment["number"] and r.get(SNAPSHOT_FIELD)]
        if not records:
            continue
        snapshots = []
        for r in records:
            trajectory = r.get("trajectory")
            rupture = r.get("final_position") if r["outcome"] == "rupture" else None
            snapshots.append(ValueSnapshot(
                int(r["episode"]), tuple(float(v) for v in r[SNAPSHOT_FIELD]),
                None if trajectory is None else np.asarray(trajectory, dtype=float).reshape(-1, 3),
                None if rupture is None else tuple(float(c) for c in rupture)))
        # The plane of all the experiment's kept paths, not only the snapshots' (the early ones are short).
        paths = [r.get("trajectory") for r in episodes if r["experiment"] == experiment["number"]]
        return ShowcaseSnapshots(tip, f"{tip}/{experiment['number']}", tuple(snapshots),
                                 direction_xy=trajectories_plane(paths), kind=kind,
                                 settings=tuple(sorted(settings.items())) if isinstance(settings, dict) else ())
    return None


def from_tips(tips: Sequence[str], profiles_root: Path) -> ReportStatistics:
    """One group per tip, read from the tips' profiles; the confirmation states go into the settings."""
    groups, states, showcase = [], {}, None
    for tip in tips:
        try:
            store = TipStore.for_tip(profiles_root, tip)
            if not store.exists():
                raise ReportError(f"no such tip {tip!r} under {profiles_root} (no profile)")
            memory = store.load()
        except (ProfileError, ValueError) as exc:
            raise ReportError(str(exc)) from None
        try:
            group, counts = tip_group(tip, memory.experiments, memory.episodes)
        except (KeyError, TypeError, ValueError) as exc:
            raise ReportError(f"tip {tip}: an episode record the report cannot read ({exc.__class__.__name__}: {exc})") from None
        if not group.experiments:
            raise ReportError(f"tip {tip} has no finished experiment to report")
        showcase = showcase or tip_showcase(tip, memory.experiments, memory.episodes, memory.agent_kind,
                                            memory.agent_state.get("config"))
        groups.append(group)
        states[tip] = dict(counts)
    return report_statistics(groups, f"tips {', '.join(tips)}", showcase, {"confirmation_states": states},
                             group_label="tip")
