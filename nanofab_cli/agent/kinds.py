"""The registry of agent kinds: for each, its variants, how to make and rebuild one, its arrays and its figure.

A kind is a way of lifting with its own state: the paper's Q-agent (`q-network`: a dueling
Q-network trained by Expected SARSA on prioritized replay and Dyna-style model samples, with rupture
avoidance), whose four variants (Fig. 2D) are its configurations, and the corridor planner
(`corridor-planner`, variant `plan`: agent/corridor_planner.py). The variants of all kinds are the
`simulate --agent` choices; a profile records the kind of its agent, so that a tip keeps it.

This module and everything it imports load no torch: `simulate --help`, the report of a results
file and the profile's metadata read the registry without it. A kind names its agent class and its
profile arrays as `module:attribute` and they are imported when an agent is made or a profile read.

A new kind adds its modules (its agent class, which satisfies interface.LiftingAgent, and its
ProfileArrays) and one entry to KINDS; nothing that drives agents changes.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping

from nanofab_cli.agent.config import VARIANTS as Q_NETWORK_VARIANTS
from nanofab_cli.agent.planner_config import VARIANTS as CORRIDOR_PLANNER_VARIANTS

if TYPE_CHECKING:
    from nanofab_cli.agent.interface import LiftingAgent, ProfileArrays


class UnknownKindError(ValueError):
    """A kind of agent that this nanofab does not know (a profile written by another nanofab, or a typo)."""


@dataclass(frozen=True)
class AgentKind:
    """One kind of agent: what the registry knows of it without importing it."""

    name: str
    """Its name in profiles (meta.yaml's agent_kind) and results files."""
    summary: str
    """One line on what it does."""
    variants: tuple[str, ...]
    """Its configurations that `simulate --agent` offers, the default first."""
    agent_class: str
    """`module:attribute` of its agent class, which satisfies interface.LiftingAgent."""
    profile_arrays: str
    """`module:attribute` of its interface.ProfileArrays: its files of arrays in a tip's profile."""
    figure: str | None
    """The report's figure of its snapshots (report/build.py's FIGURE_NAMES key), None if it has none."""
    memory: str
    """`module:attribute` of its estimate of one run's peak memory in a simulation, bytes:
    f(variant, max_episodes, options) (benchmark/capacity.py plans `simulate --runs` with it)."""
    settings: tuple[str, ...] = ()
    """The settings of a simulation that are options of this kind (the Q-agent's bounded_target, which
    `simulate --paper-target` turns off); a kind is given only its own."""
    options: str | None = None
    """`module:attribute` of its options.Options (torch-free): the settings of its configuration that
    `simulate --agent-option NAME=VALUE` may give; None: it takes none."""

    @property
    def default_variant(self) -> str:
        """The variant a tip's fresh agent of this kind is made as."""
        return self.variants[0]

    def agent_type(self) -> type[LiftingAgent]:
        """Its agent class (imported now: it loads torch)."""
        return _resolve(self.agent_class)

    def create(self, variant: str | None = None, runs: int = 1, seed: int = 0,
               options: Mapping[str, Any] | None = None) -> LiftingAgent:
        """A new agent of `runs` runs of `variant` (default: the kind's default), seeded, with the kind's `options`."""
        return self.agent_type().create(variant or self.default_variant, runs, seed=seed, options=options)

    def option_names(self) -> tuple[str, ...]:
        """The settings `simulate --agent-option` may give it (options.Options.names)."""
        return () if self.options is None else _resolve(self.options).names()

    def parse_options(self, variant: str, given: Mapping[str, Any]) -> dict[str, Any]:
        """`given` (name -> text or value) typed and checked against `variant`'s configuration; a ValueError of one
        line names a setting it does not have, or a value it cannot take (options.Options.parse)."""
        if self.options is None:
            if given:
                raise ValueError(f"agents of kind {self.name} take no agent options")
            return {}
        return _resolve(self.options).parse(variant, given)

    def options_of(self, settings: Mapping[str, Any]) -> dict[str, Any]:
        """Of a simulation's settings, those that are options of this kind and given (a None is not given:
        each variant then keeps its own default)."""
        own = set(self.settings) | set(self.option_names())
        return {name: value for name, value in settings.items() if name in own and value is not None}

    def bytes_per_run(self, variant: str, max_episodes: int, options: Mapping[str, Any] | None = None) -> int:
        """One run's peak memory in a simulation of `max_episodes` episodes (imported now: it may load torch)."""
        return int(_resolve(self.memory)(variant, max_episodes, options))

    def from_state(self, state: dict[str, Any]) -> LiftingAgent:
        """The agent whose state_dict `state` is (a tip's memory, a pretrained agent)."""
        return self.agent_type().from_state_dict(state)

    def defaults_taken(self, state: dict[str, Any]) -> dict[str, Any]:
        """The settings that `state`'s configuration lacks (saved before they existed), with the defaults the
        agent rebuilt from it takes for them (imported now: it loads torch)."""
        arrays = self.arrays()
        saved = arrays.config(state)
        rebuilt = arrays.config(self.from_state(state).state_dict())
        return {name: value for name, value in rebuilt.items() if name not in saved}

    def arrays(self) -> ProfileArrays:
        """Its arrays in a tip's profile (imported now)."""
        return _resolve(self.profile_arrays)


def _resolve(reference: str) -> Any:
    module, _, attribute = reference.partition(":")
    return getattr(importlib.import_module(module), attribute)


Q_NETWORK = AgentKind(
    name="q-network",
    summary="the paper's agent: a dueling Q-network, Expected SARSA, Dyna-style model samples, rupture avoidance",
    variants=Q_NETWORK_VARIANTS,
    agent_class="nanofab_cli.agent.learner:Agent",
    profile_arrays="nanofab_cli.agent.q_profile:ARRAYS",
    figure="value_function",
    memory="nanofab_cli.agent.q_memory:estimate",
    settings=("bounded_target",),
    options="nanofab_cli.agent.config:OPTIONS",
)

CORRIDOR_PLANNER = AgentKind(
    name="corridor-planner",
    summary="believes the bond holds in a corridor, draws one from what the episodes showed, plans a lattice path along it",
    variants=CORRIDOR_PLANNER_VARIANTS,
    agent_class="nanofab_cli.agent.corridor_planner:CorridorPlanner",
    profile_arrays="nanofab_cli.agent.corridor_profile:ARRAYS",
    figure="hold_probability",
    memory="nanofab_cli.agent.planner_config:bytes_per_run",
    options="nanofab_cli.agent.planner_config:OPTIONS",
)

KINDS: dict[str, AgentKind] = {kind.name: kind for kind in (Q_NETWORK, CORRIDOR_PLANNER)}
"""Every kind this nanofab knows, by name, in the order the report and `simulate --agent` list them."""

DEFAULT_KIND = Q_NETWORK.name
"""The kind of a tip's agent unless another is chosen, and of every profile and results file that names none."""

VARIANTS: tuple[str, ...] = tuple(v for kind in KINDS.values() for v in kind.variants)
"""Every variant of every kind: the `simulate --agent` choices and the report's order (Fig. 2D's four first)."""


def get(name: str) -> AgentKind:
    """The kind called `name`; UnknownKindError naming the kinds this nanofab knows."""
    if not isinstance(name, str) or name not in KINDS:
        raise UnknownKindError(f"{name!r:.40} is not a kind of agent this nanofab knows (it knows {', '.join(KINDS)})")
    return KINDS[name]


def of_variant(variant: str) -> AgentKind:
    """The kind whose variant `variant` is; UnknownKindError listing the variants."""
    for kind in KINDS.values():
        if variant in kind.variants:
            return kind
    raise UnknownKindError(f"unknown agent variant {variant!r}; choose one of {', '.join(VARIANTS)}")


def implied_kind(variant: str) -> str:
    """The kind of a variant named in a results file that names no kind: its own if registered, else the
    Q-agent's (every results file written before kinds existed is the Q-agent's)."""
    for kind in KINDS.values():
        if variant in kind.variants:
            return kind.name
    return DEFAULT_KIND
