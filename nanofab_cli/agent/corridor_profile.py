"""The corridor planner's state in a tip's profile: two files of arrays, how its state_dict maps to them, what they may hold.

evidence.npz holds what every episode showed, as data: per evidence row (one per episode, its length
free) the lateral lattice position at each z layer and whether the bond held there (1), broke there
(-1) or the episode never got there (0), and the episode it was (-1: inherited from another tip, -2: a
row left empty); for a person reading the profile, this tip's rupture positions in Å as well.
belief.pt holds the episode counts, the corridor last drawn from the belief (centre x, y and radius
at each layer, Å), the corridors drawn with it for the plan's posterior predictive below radial_from
(the same, per corridor; a profile saved before them lacks them, and its plan uses the drawn corridor
alone until the next draw), their planes of the bonding region (direction, tilt, offset per corridor; a profile
saved before 2026-12-24's thirteenth session, or with bonding_radius 0, lacks them, and its plan weighs the bonding
region by the corridors until the next draw) and the random generator's state.

The store has checked every array's name, dtype and shape against a fresh agent's (profile_schema.check_arrays);
what is left here is what only this agent knows. No I/O.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import torch

from nanofab_cli.agent import lattice
from nanofab_cli.agent.interface import ArrayFile
from nanofab_cli.agent.planner_config import (EMPTY, HELD, RETIRED, RUPTURED, SNAPSHOT_CORRIDOR, UNSEEN,
                                              PlannerConfig, predictive_shape, saved_config)
from nanofab_cli.field_checks import SchemaError, found, is_number, mapping

EVIDENCE = ArrayFile(
    "evidence.npz",
    free_axes={"trail": 1, "outcome": 1, "recorded": 1},  # the number of evidence rows
    for_people=("rupture_positions_angstrom",),
)
BELIEF = ArrayFile("belief.pt", optional=("predictive", "planes"))
_BELIEF_ARRAYS = ("episodes", "corridor", "predictive", "planes", "generator")
"""The state's entries in belief.pt; `predictive` is missing from a state and a file saved before it, and from those of a
planner with predictive_corridors 0; `planes` from those too, and from those saved before them or with bonding_radius 0."""


def rupture_positions(evidence: dict[str, np.ndarray]) -> np.ndarray:
    """This tip's rupture positions (Å) of run 0, for a reader of the profile (inherited rows left out)."""
    trail, outcome, recorded = evidence["trail"], evidence["outcome"], evidence["recorded"]
    if trail.shape[0] == 0 or trail.shape[1] == 0:
        return np.zeros((0, 3))
    own = recorded[0] >= 0
    rows, layers = np.nonzero((outcome[0] == RUPTURED) & own[:, None])
    lateral = trail[0, rows, layers].astype(float) * lattice.LATERAL_STEP_ANGSTROM
    return np.column_stack([lateral, layers * lattice.Z_STEP_ANGSTROM]) if len(rows) else np.zeros((0, 3))


class CorridorPlannerArrays:
    """interface.ProfileArrays of the corridor planner (corridor_planner.CorridorPlanner)."""

    files = (EVIDENCE, BELIEF)

    def arrays(self, state: dict[str, Any]) -> dict[str, dict[str, Any]]:
        evidence = {name: state[name].numpy() for name in ("trail", "outcome", "recorded")}
        return {
            EVIDENCE.name: {**evidence, "rupture_positions_angstrom": rupture_positions(evidence)},
            BELIEF.name: {name: state[name].clone() for name in _BELIEF_ARRAYS if name in state},
        }

    def state(self, arrays: dict[str, dict[str, Any]], config: dict[str, Any]) -> dict[str, Any]:
        evidence, belief = arrays[EVIDENCE.name], arrays[BELIEF.name]
        return {
            "config": dict(config),
            **{name: torch.from_numpy(np.array(evidence[name])) for name in ("trail", "outcome", "recorded")},
            **{name: belief[name].clone() for name in _BELIEF_ARRAYS if name in belief},
        }

    def config(self, state: dict[str, Any]) -> dict[str, Any]:
        return dict(state["config"])

    def episodes_in_memory(self, state: dict[str, Any]) -> int:
        return int(state["episodes"].max()) if state["episodes"].numel() else 0

    def check_config(self, config: Any) -> None:
        """PlannerConfig's fields only, each a number of its type within its range; a missing one takes its default,
        a retired one (planner_config.RETIRED, saved by an earlier version) is left aside."""
        mapping("", config)
        names = [f.name for f in dataclasses.fields(PlannerConfig)]
        for key, value in config.items():
            if key in RETIRED:
                continue
            if key not in names:
                raise SchemaError(key, f"not a setting of the corridor planner (the settings are {', '.join(names)})")
            whole = key in ("particles", "window", "predictive_corridors")
            if isinstance(value, bool) or not (isinstance(value, int) if whole else is_number(value)):
                raise SchemaError(key, f"must be {'a whole number' if whole else 'a number'}, found {found(value)}")
        try:
            saved_config(config)
        except (TypeError, ValueError) as exc:
            raise SchemaError("", str(exc)) from None

    def check(self, file: str, arrays: dict[str, Any]) -> None:
        if file == EVIDENCE.name:
            _check_evidence(arrays)
        else:
            _check_belief(arrays)

    def check_snapshot(self, field: str, values: list) -> None:
        """The drawn corridor (centre x, y and radius at each of the LAYERS + 1 layers) and, optionally, the
        predictive corridors after it and their planes (planner_config.SNAPSHOT_CORRIDOR): finite numbers, radii
        positive."""
        if not all(is_number(v) and math.isfinite(v) for v in values):
            raise SchemaError(field, "must be finite numbers: the drawn corridor's and its predictive corridors'")
        try:
            count, layers = predictive_shape(values)
        except ValueError as exc:
            raise SchemaError(field, str(exc)) from None
        radii = values[2:SNAPSHOT_CORRIDOR:3] + values[SNAPSHOT_CORRIDOR + 4:SNAPSHOT_CORRIDOR + 2 + 3 * count * layers:3]
        if min(radii) <= 0:
            raise SchemaError(field, "holds a corridor radius that is not positive")


def _check_evidence(evidence: dict[str, np.ndarray]) -> None:
    outcome, recorded = evidence["outcome"], evidence["recorded"]
    if not np.isin(outcome, (HELD, RUPTURED, UNSEEN)).all():
        raise SchemaError("outcome", "must hold 1 (held), -1 (ruptured) or 0 (not reached) only")
    if (recorded < EMPTY).any():
        raise SchemaError("recorded", "episode numbers must be -2 (empty), -1 (inherited) or from 0 on")
    if ((outcome == RUPTURED).sum(axis=-1) > 1).any():
        raise SchemaError("outcome", "an episode ends at its first rupture: a row holds more than one")
    empty = recorded == EMPTY
    if (outcome[empty] != UNSEEN).any():
        raise SchemaError("outcome", "an empty row (recorded -2) holds evidence")


def _check_belief(belief: dict[str, torch.Tensor]) -> None:
    if bool((belief["episodes"] < 0).any()):
        raise SchemaError("episodes", "must not be negative")
    for name in ("corridor", "predictive"):
        if name in belief and bool((belief[name][..., 2] <= 0).any()):
            raise SchemaError(name, "holds a radius that is not positive")
    try:
        torch.Generator().set_state(belief["generator"])
    except (RuntimeError, ValueError) as exc:
        raise SchemaError("generator", f"not the state of a random generator ({str(exc)[:60]})") from None


ARRAYS = CorridorPlannerArrays()
"""The corridor planner's kind names this (kinds.CORRIDOR_PLANNER.profile_arrays)."""
