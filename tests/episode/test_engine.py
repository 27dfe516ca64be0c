"""The lift engine on the simulated microscope, with scripted operators."""

import copy
import signal

import pytest
import torch

from drivers.factory import SimulatedStation, open_microscope
from drivers.simulated.tip import SimulatedTip
from nanofab_cli.episode.detection import Calibration
from nanofab_cli.episode.engine import Interrupts, LiftEngine, new_experiment
from nanofab_cli.episode.session import starting_memory
from nanofab_cli.episode.states import State
from nanofab_cli.store import TipStore

EASY = 2.5  # a strong tip: wide hoses, so that a fresh agent succeeds in a few episodes


class Scripted:
    def __init__(self, *choices):
        self.choices, self.asked = list(choices), []

    def choose(self, reason, last_episode):
        self.asked.append((reason, last_episode))
        return self.choices.pop(0)


def make_engine(tmp_path, operator, interrupts=None, tip_strength=EASY, seed=0, max_episodes=60, observers=()):
    store = TipStore.for_tip(tmp_path, "T")
    memory = starting_memory("T", "fresh", seed)
    new_experiment(memory)
    store.save(memory)
    microscope = open_microscope(SimulatedStation(tip=SimulatedTip(strength=tip_strength), seed=seed))
    engine = LiftEngine(microscope, store, memory, Calibration(), operator, interrupts or Interrupts(),
                        max_episodes=max_episodes, observers=list(observers))
    return engine, store, microscope


def test_a_seeded_lift_reaches_success_and_ends_at_the_origin(tmp_path):
    states = []
    engine, store, microscope = make_engine(tmp_path, Scripted(), observers=[lambda e: states.append(e.state)])
    summary = engine.run()
    assert summary.outcome == "success"
    assert states[-1] is State.DONE
    assert microscope.positioner.position() == (0.0, 0.0, 0.0)
    saved = store.load()
    assert saved.experiments[-1]["state"] == "success"
    assert saved.experiments[-1]["n"] == summary.episodes == len(saved.episodes)
    assert [e["episode"] for e in saved.episodes] == list(range(1, summary.episodes + 1))
    assert saved.episodes[-1]["final_position"][2] >= 14.0
    assert all(e["outcome"] == "rupture" for e in saved.episodes[:-1])


def test_the_same_seed_gives_the_same_lift(tmp_path):
    a, _, _ = make_engine(tmp_path / "a", Scripted(), seed=3)
    b, _, _ = make_engine(tmp_path / "b", Scripted(), seed=3)
    ra, rb = a.run(), b.run()
    assert [e["final_position"] for e in ra.episode_records] == [e["final_position"] for e in rb.episode_records]


def test_discard_returns_the_agent_exactly_to_its_state_before_the_episode(tmp_path):
    interrupts = Interrupts()
    snapshots = {}
    engine = None

    def observer(event):
        # after episode 1 is trained and saved, remember the agent; interrupt after episode 2
        if event.kind == "state" and event.state is State.APPROACH and engine is not None:
            done = engine.episodes_done()
            snapshots.setdefault(done, copy.deepcopy(engine.agent.state_dict()))
        if event.kind == "episode" and event.data["record"]["episode"] == 2:
            interrupts.request()
        if event.kind == "message" and "discarded" in event.data["text"]:
            snapshots["after discard"] = copy.deepcopy(engine.agent.state_dict())

    operator = Scripted("discard", "quit")
    engine, store, microscope = make_engine(tmp_path, operator, interrupts, tip_strength=1.0, observers=[observer])
    summary = engine.run()
    assert summary.outcome == "stopped"
    assert operator.asked[0][1]["episode"] == 2  # the operator was offered episode 2
    after = snapshots["after discard"]
    before = snapshots[1]
    for key in ("params", "target_params", "episodes", "train_steps", "generator"):
        assert torch.equal(after[key], before[key]), key
    n = int(before["experience"]["size"].max())
    assert int(after["experience"]["size"].max()) == n
    assert torch.equal(after["experience"]["data"][:, :n], before["experience"]["data"][:, :n])
    # episode 2 was run again after the discard, then interrupted again and the operator quit
    saved = store.load()
    assert [e["episode"] for e in saved.episodes] == [1, 2]
    assert microscope.positioner.position() == (0.0, 0.0, 0.0)


def test_an_interrupt_mid_episode_abandons_it_and_keeps_the_saved_memory(tmp_path):
    interrupts = Interrupts()

    def observer(event):
        if event.kind == "step" and event.data["episode"] == 2 and event.data["step"] == 3:
            interrupts.request()

    engine, store, microscope = make_engine(tmp_path, Scripted("quit"), interrupts, tip_strength=1.0,
                                            observers=[observer])
    summary = engine.run()
    assert summary.outcome == "stopped"
    saved = store.load()
    assert len(saved.episodes) == 1
    assert int(engine.agent.experience.size[0]) == saved.episodes[0]["steps"]
    assert microscope.positioner.position() == (0.0, 0.0, 0.0)


def test_a_bond_that_does_not_reform_pauses_for_the_operator(tmp_path):
    engine, store, microscope = make_engine(tmp_path, Scripted("quit"))
    engine.sleep = lambda s: None
    engine.calibration = Calibration(baseline_current_amps=1.0)  # never reached: the bond never "re-forms"
    summary = engine.run()
    assert summary.outcome == "stopped"
    assert "did not re-form" in engine.operator.asked[0][0]


def test_the_episode_limit_ends_the_experiment_as_an_agent_failure(tmp_path):
    engine, store, _ = make_engine(tmp_path, Scripted(), tip_strength=1.0, max_episodes=2)
    summary = engine.run()
    assert summary.outcome == "limit" and summary.episodes == 2
    assert store.load().experiments[-1]["state"] == "limit"


# --- stop signals: taken at the next checkpoint, or at once while the operator is asked


def test_a_stop_signal_mid_episode_lets_the_step_in_hand_finish_then_stops_at_the_origin(tmp_path):
    interrupts = Interrupts()
    steps, asked_at = [], []

    def observer(event):
        if event.kind == "step":
            steps.append((event.data["episode"], event.data["step"]))
            if event.data["episode"] == 2 and event.data["step"] == 3:
                interrupts.on_signal(signal.SIGTERM)
                asked_at.append(steps[-1])

    operator = Scripted()
    engine, store, microscope = make_engine(tmp_path, operator, interrupts, tip_strength=1.0, observers=[observer])
    summary = engine.run()
    assert summary.outcome == "stopped" and summary.stop_signal == signal.SIGTERM
    assert "SIGTERM" in summary.reason
    assert steps[-1] == asked_at[0]  # no step after the one in hand
    assert operator.asked == []  # a stop, not a pause
    assert microscope.positioner.position() == (0.0, 0.0, 0.0)
    saved = store.load()
    assert [e["episode"] for e in saved.episodes] == [1] and summary.episodes == 1
    assert int(engine.agent.experience.size[0]) == saved.episodes[0]["steps"]  # episode 2 forgotten


def test_two_ctrl_c_before_the_checkpoint_stop_without_asking(tmp_path):
    interrupts = Interrupts()

    def observer(event):
        if event.kind == "step" and event.data["episode"] == 1 and event.data["step"] == 2:
            interrupts.on_signal(signal.SIGINT)
            interrupts.on_signal(signal.SIGINT)

    operator = Scripted()
    engine, store, microscope = make_engine(tmp_path, operator, interrupts, observers=[observer])
    summary = engine.run()
    assert summary.outcome == "stopped" and summary.stop_signal == signal.SIGINT
    assert operator.asked == [] and summary.episodes == 0 and store.load().episodes == []


class SignalledWhileAsked:
    """An operator at whose prompt a signal arrives (the handler runs while the prompt waits)."""

    def __init__(self, interrupts, signum):
        self.interrupts, self.signum, self.asked = interrupts, signum, 0

    def choose(self, reason, last_episode):
        self.asked += 1
        self.interrupts.on_signal(self.signum)
        return "resume"  # never reached: the signal ends the wait


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_a_stop_signal_at_the_operators_prompt_stops_at_once(tmp_path, signum):
    interrupts = Interrupts()

    def observer(event):
        if event.kind == "step" and event.data["episode"] == 2 and event.data["step"] == 1:
            interrupts.on_signal(signal.SIGINT)  # the first Ctrl-C: a pause

    operator = SignalledWhileAsked(interrupts, signum)
    engine, store, microscope = make_engine(tmp_path, operator, interrupts, tip_strength=1.0, observers=[observer])
    summary = engine.run()
    assert operator.asked == 1
    assert summary.outcome == "stopped" and summary.stop_signal == signum
    assert microscope.positioner.position() == (0.0, 0.0, 0.0)
    assert summary.episodes == len(store.load().episodes) == 1


def test_a_stop_signal_while_training_keeps_the_finished_episode(tmp_path):
    interrupts = Interrupts()
    printed = []
    engine, store, microscope = make_engine(tmp_path, Scripted(), interrupts, tip_strength=1.0,
                                            observers=[episode_lines(printed)])
    train = engine.agent.train

    def train_then_signal():
        train()
        if int(engine.agent.episodes[0]) == 2:
            interrupts.on_signal(signal.SIGTERM)

    engine.agent.train = train_then_signal
    summary = engine.run()
    saved = store.load()
    assert summary.outcome == "stopped"
    assert [e["episode"] for e in saved.episodes] == [1, 2] == printed
    assert summary.episodes == 2


# --- what is printed as finished is what is saved


def episode_lines(printed):
    """An observer collecting the episodes the display would print as finished."""

    def observe(event):
        if event.kind == "episode":
            printed.append(event.data["record"]["episode"])

    return observe


class InterruptedSave(TipStore):
    """A store whose save is interrupted (Ctrl-C without the CLI's handler) when it would save episode `at`."""

    def __init__(self, folder, tip, at):
        super().__init__(folder, tip)
        self.at = at

    def save(self, memory):
        if len(memory.episodes) == self.at:
            raise KeyboardInterrupt
        return super().save(memory)


@pytest.mark.parametrize("where", ["train", "save"])
def test_an_interrupt_between_the_end_of_an_episode_and_its_save_neither_saves_nor_reports_it(tmp_path, where):
    printed = []
    engine, store, microscope = make_engine(tmp_path, Scripted(), tip_strength=1.0, observers=[episode_lines(printed)])
    if where == "save":
        engine.store = InterruptedSave(store.folder, "T", at=3)
    else:
        train = engine.agent.train

        def interrupted_train():
            if int(engine.agent.episodes[0]) == 3:
                raise KeyboardInterrupt
            train()

        engine.agent.train = interrupted_train
    summary = engine.run()
    saved = store.load()
    assert summary.outcome == "stopped"
    assert [e["episode"] for e in saved.episodes] == [1, 2]
    assert summary.episodes == len(saved.episodes) == len(summary.episode_records)
    assert printed == [1, 2]
    assert engine.memory.episodes == saved.episodes  # a resume starts at episode 3 again
    assert int(engine.agent.episodes[0]) == 2  # and the agent is back at its saved state
    assert microscope.positioner.position() == (0.0, 0.0, 0.0)
