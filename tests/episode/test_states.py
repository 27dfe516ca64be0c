import pytest

from nanofab_cli.episode.states import TERMINAL, TRANSITIONS, State, TransitionError, check_transition

WORKING = [s for s in State if s not in TERMINAL]


def test_every_state_has_a_row():
    assert set(TRANSITIONS) == set(State)


@pytest.mark.parametrize("state", WORKING)
def test_safe_stop_is_reachable_from_every_working_state(state):
    assert State.STOPPED in TRANSITIONS[state]


@pytest.mark.parametrize("state", [s for s in WORKING if s is not State.PAUSED])
def test_pause_is_reachable_from_every_active_state(state):
    assert State.PAUSED in TRANSITIONS[state]


@pytest.mark.parametrize("state", sorted(TERMINAL))
def test_terminal_states_go_nowhere(state):
    assert TRANSITIONS[state] == frozenset()


def test_the_episode_cycle_is_allowed_and_nothing_else():
    expected = {
        State.APPROACH: {State.EPISODE, State.PAUSED, State.STOPPED},
        State.EPISODE: {State.EPISODE, State.RUPTURE, State.SUCCESS, State.PAUSED, State.STOPPED},
        State.RUPTURE: {State.RESET, State.PAUSED, State.STOPPED},
        State.SUCCESS: {State.RESET, State.PAUSED, State.STOPPED},
        State.RESET: {State.TRAIN, State.PAUSED, State.STOPPED},
        State.TRAIN: {State.APPROACH, State.DONE, State.PAUSED, State.STOPPED},
        State.PAUSED: {State.APPROACH, State.STOPPED},
        State.DONE: set(),
        State.STOPPED: set(),
    }
    for a in State:
        for b in State:
            if b in expected[a]:
                check_transition(a, b)
            else:
                with pytest.raises(TransitionError):
                    check_transition(a, b)
