"""The lift run engine's states and their allowed transitions, as data (bluesky's run-engine style)."""

from __future__ import annotations

from enum import Enum


class State(str, Enum):
    APPROACH = "approach"
    """Go to the origin and wait until the bond is there (the current back at its bonded level)."""
    EPISODE = "episode"
    """The agent chooses with T_act, the tip moves and settles, the current is read and classified."""
    RUPTURE = "rupture"
    SUCCESS = "success"
    RESET = "reset"
    """Back to the origin, in steps no larger than the configured maximum step."""
    TRAIN = "train"
    """The agent trains on its experience, then the profile is saved."""
    PAUSED = "paused"
    """Tip at the origin, everything persisted; the operator decides: resume, discard the last episode, or quit."""
    DONE = "done"
    """The experiment ended: a success, or the episode limit (an agent failure)."""
    STOPPED = "stopped"
    """Safe stop: tip at the origin, everything persisted."""


TERMINAL = frozenset({State.DONE, State.STOPPED})

_ALWAYS = {State.PAUSED, State.STOPPED}

TRANSITIONS: dict[State, frozenset[State]] = {
    State.APPROACH: frozenset({State.EPISODE} | _ALWAYS),
    State.EPISODE: frozenset({State.EPISODE, State.RUPTURE, State.SUCCESS} | _ALWAYS),
    State.RUPTURE: frozenset({State.RESET} | _ALWAYS),
    State.SUCCESS: frozenset({State.RESET} | _ALWAYS),
    State.RESET: frozenset({State.TRAIN} | _ALWAYS),
    State.TRAIN: frozenset({State.APPROACH, State.DONE} | _ALWAYS),
    State.PAUSED: frozenset({State.APPROACH, State.STOPPED}),
    State.DONE: frozenset(),
    State.STOPPED: frozenset(),
}
"""For each state, the states it may go to next. Terminal states go nowhere."""


class TransitionError(RuntimeError):
    """A transition the table does not allow: a bug in the engine."""


def check_transition(current: State, new: State) -> None:
    if new not in TRANSITIONS[current]:
        raise TransitionError(f"{current.name} -> {new.name} is not an allowed transition")
