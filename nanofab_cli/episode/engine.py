"""The lift run engine: one experiment (one molecule) of episodes, as an explicit state machine.

APPROACH -> EPISODE -> RUPTURE | SUCCESS -> RESET -> TRAIN -> APPROACH ... -> DONE, with PAUSED and
STOPPED reachable from every working state. The engine talks to the microscope only through the
driver Protocols (drivers/protocols.py: Microscope, Positioner, JunctionReadout), to the agent only
through the LiftingAgent Protocol (agent/interface.py; its kind from agent/kinds.py), to the task only
through drivers/task.py, and to the profile only through the store.

Interrupts: the first Ctrl-C lets the step in hand finish, returns the tip to the origin and pauses; the
episode in progress is abandoned (the agent returns to its last saved state). A second Ctrl-C, or any
other stop signal (SIGTERM, SIGHUP, SIGQUIT), asks for a stop: the step in hand finishes, the episode in
progress is abandoned, the tip returns to the origin and the run ends STOPPED, everything saved kept.
Requests are honoured at checkpoints (between steps, between approach readings, after a save), never
in the middle of a move or of an instrument's reply; only a wait where nothing moves (the operator's
answer) is cut short at once.

What is reported as finished is what is saved: an episode's "episode" event, which the display prints
and the summary counts, comes after the store has saved it.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Protocol

import torch

from drivers.protocols import Microscope
from drivers.signals import Stopped, deferred, describe
from drivers.task import REWARD
from nanofab_cli.agent import kinds, lattice
from nanofab_cli.episode.detection import Calibration, StepOutcome, classify_step
from nanofab_cli.episode.states import TERMINAL, State, check_transition
from nanofab_cli.store import TipMemory, TipStore, now_iso

log = logging.getLogger(__name__)

DEFAULT_MAX_EPISODES = 150
APPROACH_READS = 20
"""How many readings APPROACH waits for the bond before it pauses for the operator."""
APPROACH_INTERVAL_S = 0.05
VALUE_SNAPSHOT_EPISODES = (1, 2, 5, 10, 20, 40)
"""After these episodes of an experiment (and after its last) the live weights go into the episode log,
for the report's value-function figure: at most seven small snapshots per experiment."""


class Operator(Protocol):
    """Whoever answers when the engine pauses."""

    def choose(self, reason: str, last_episode: dict[str, Any] | None) -> str:
        """'resume', 'discard' (the last completed episode) or 'quit'."""


@dataclass
class Interrupts:
    """What the operator and the signals asked for: a pause (Ctrl-C once) or a stop (everything else).

    The CLI routes every stop signal (drivers.signals.stop_signals) to `on_signal`; the engine takes
    the requests at its checkpoints.
    """

    count: int = 0
    """Pause requests not yet taken."""
    stop_signal: int | None = None
    """The first stop signal received, once a stop is asked for."""
    _waiting: bool = field(default=False, repr=False)

    def request(self) -> None:
        """Pause at the next checkpoint."""
        self.count += 1

    def request_stop(self, signum: int) -> None:
        """Stop at the next checkpoint; at once if the engine is waiting for the operator."""
        if self.stop_signal is None:
            self.stop_signal = signum
        if self._waiting:
            self._waiting = False
            raise Stopped(self.stop_signal)

    def on_signal(self, signum: int) -> None:
        """A signal handler's work: a first Ctrl-C asks for a pause; a second one, or any other stop signal, a stop."""
        if signum == signal.SIGINT and self.count == 0 and self.stop_signal is None and not self._waiting:
            self.request()
        else:
            self.request_stop(signum)

    def take(self) -> bool:
        """Whether a pause was asked for (and forget the request)."""
        pending = self.count > 0
        self.count = 0
        return pending

    @contextlib.contextmanager
    def waiting(self) -> Iterator[None]:
        """Around a wait in which nothing moves: a stop asked for before or during it ends it (Stopped)."""
        if self.stop_signal is not None:
            raise Stopped(self.stop_signal)
        self._waiting = True
        try:
            yield
        finally:
            self._waiting = False


@dataclass
class Event:
    """What the engine reports to its observers (the live display, the step log)."""

    kind: str  # "state", "step", "episode", "message"
    state: State
    data: dict[str, Any] = field(default_factory=dict)


@dataclass
class LiftSummary:
    tip: str
    experiment: int
    outcome: str  # "success", "limit", "stopped"
    episodes: int
    """The experiment's episodes that are saved in the tip's profile (the one in progress at a stop is not)."""
    reason: str = ""
    episode_records: list[dict[str, Any]] = field(default_factory=list)
    stop_signal: int | None = None
    """The signal that stopped the run, if one did."""
    where_left: str | None = None
    """Where the microscope left the tip once closed, where its station says more than "at the origin" (a Nanonis
    controller: the origin and the Z controller); set by the lift job, not by the engine."""


class LiftEngine:
    """Runs the episodes of one experiment on one microscope with one agent (a batch of one)."""

    def __init__(
        self,
        microscope: Microscope,
        store: TipStore,
        memory: TipMemory,
        calibration: Calibration,
        operator: Operator,
        interrupts: Interrupts,
        max_episodes: int = DEFAULT_MAX_EPISODES,
        observers: list[Callable[[Event], None]] | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        self.microscope = microscope
        self.store = store
        self.memory = memory
        self.calibration = calibration
        self.operator = operator
        self.interrupts = interrupts
        self.max_episodes = max_episodes
        self.observers = observers or []
        self.sleep = sleep
        self.agent = kinds.get(memory.agent_kind).from_state(memory.agent_state)
        self.state = State.APPROACH
        self.reference_current: float | None = calibration.baseline_current_amps
        self.pause_reason = ""
        self.stop_reason = ""
        self._episode: dict[str, Any] | None = None

    # -- plumbing ---------------------------------------------------------------------------------

    def _emit(self, kind: str, **data: Any) -> None:
        event = Event(kind, self.state, data)
        for observer in self.observers:
            observer(event)

    def _go(self, new: State) -> None:
        check_transition(self.state, new)
        self.state = new
        self._emit("state")

    @property
    def experiment(self) -> dict[str, Any]:
        running = self.memory.experiment_in_progress
        assert running is not None, "the engine runs inside an experiment"
        return running

    def episodes_done(self) -> int:
        number = self.experiment["number"]
        return sum(1 for e in self.memory.episodes if e["experiment"] == number)

    # -- the loop ---------------------------------------------------------------------------------

    def run(self) -> LiftSummary:
        """Run until DONE or STOPPED; the tip is at the origin whatever happens."""
        handlers = {
            State.APPROACH: self._approach,
            State.EPISODE: self._run_episode,
            State.RUPTURE: self._reset_after_outcome,
            State.SUCCESS: self._reset_after_outcome,
            State.RESET: self._reset,
            State.TRAIN: self._train,
            State.PAUSED: self._paused,
        }
        self._emit("state")
        try:
            while self.state not in TERMINAL:
                handlers[self.state]()
        except (KeyboardInterrupt, Stopped):
            # KeyboardInterrupt: a Ctrl-C where no handler of the CLI's catches it (the engine as a library).
            self._stop()
        finally:
            self.microscope.positioner.return_to_origin()
        experiment = self.memory.experiments[-1] if self.memory.experiments else {"number": 0, "state": "none"}
        outcome = {"success": "success", "limit": "limit"}.get(experiment["state"], "stopped")
        records = [e for e in self.memory.episodes if e["experiment"] == experiment["number"]]
        signum = self.interrupts.stop_signal if outcome == "stopped" else None
        return LiftSummary(self.memory.tip, experiment["number"], outcome, len(records), self.stop_reason, records,
                           stop_signal=signum)

    def _stop(self) -> None:
        """The safe stop: the episode in progress abandoned, the tip at the origin, what is saved kept."""
        signum = self.interrupts.stop_signal
        self.stop_reason = f"stopped: {describe(signum)}" if signum is not None else "stopped by an interrupt"
        self._abandon_episode()
        self.state = State.STOPPED  # from any state, mid-transition included: no table check to fail here
        try:
            self._emit("state")
        finally:
            self.microscope.positioner.return_to_origin()

    def _pause_if_requested(self) -> bool:
        """The checkpoint: stop or pause if asked to; True if the engine left its state."""
        if self.interrupts.stop_signal is not None:
            self._stop()
            return True
        if self.interrupts.take():
            self.pause_reason = "interrupted by the operator"
            self.microscope.positioner.return_to_origin()
            self._go(State.PAUSED)
            return True
        return False

    def _approach(self) -> None:
        if self._pause_if_requested():
            return
        positioner, readout = self.microscope.positioner, self.microscope.readout
        positioner.return_to_origin()
        for _ in range(APPROACH_READS):
            current = readout.read_current()
            if self.calibration.bonded_at_origin(current, self.reference_current):
                if self.reference_current is None:
                    self.reference_current = current
                self._start_episode(current)
                self._go(State.EPISODE)
                return
            if self._pause_if_requested():
                return
            self.sleep(APPROACH_INTERVAL_S)
        self.pause_reason = (
            f"the bond did not re-form at the origin ({current:.3g} A after {APPROACH_READS} readings); "
            "check the tip and the molecule"
        )
        self._go(State.PAUSED)

    def _start_episode(self, current: float) -> None:
        self._episode = {
            "experiment": self.experiment["number"],
            "episode": self.episodes_done() + 1,
            "tip_episode": len(self.memory.episodes) + 1,
            "started": now_iso(),
            "t0": time.monotonic(),
            "index": torch.zeros(1, 3, dtype=torch.long),
            "current": current,
            "trajectory": [[0.0, 0.0, 0.0]],
            "step": 0,
        }

    def _run_episode(self) -> None:
        """Steps until a rupture or a success (or a pause)."""
        episode = self._episode
        positioner, readout = self.microscope.positioner, self.microscope.readout
        while True:
            index = episode["index"]
            action = self.agent.act(index)
            new_index = index + lattice.ACTION_STEPS[action]
            target = tuple(float(v) for v in lattice.to_angstrom(new_index)[0].double())
            positioner.move_to(target)
            current = readout.read_current()
            outcome = classify_step(episode["current"], current, target[2], self.calibration)
            reward = REWARD[outcome]
            terminal = outcome is not StepOutcome.CONTINUE
            self.agent.observe(index, action, torch.tensor([reward]), new_index, torch.tensor([terminal]),
                               torch.ones(1, dtype=torch.bool))
            episode["step"] += 1
            episode["index"], episode["current"] = new_index, current
            episode["trajectory"].append([round(v, 4) for v in target])
            self._emit("step", experiment=episode["experiment"], episode=episode["episode"], step=episode["step"],
                       position=target, action=lattice.ACTION_NAMES[int(action)], current=current,
                       reward=reward, outcome=outcome.value)
            if terminal:
                self._finish_episode(outcome, target)
                self._go(State.RUPTURE if outcome is StepOutcome.RUPTURE else State.SUCCESS)
                return
            if self._pause_if_requested():
                self._abandon_episode()
                return

    def _finish_episode(self, outcome: StepOutcome, final_position) -> None:
        """The episode's record, kept with the episode until TRAIN saves it (and only then reported)."""
        episode = self._episode
        episode["record"] = {
            "experiment": episode["experiment"],
            "episode": episode["episode"],
            "tip_episode": episode["tip_episode"],
            "outcome": outcome.value,
            "steps": episode["step"],
            "final_position": [round(v, 4) for v in final_position],
            "started": episode["started"],
            "ended": now_iso(),
            "duration_s": round(time.monotonic() - episode["t0"], 3),
            "trajectory": episode["trajectory"],
        }
        # A simulated microscope's truth, for the rehearsal's record, numbered by this experiment's episodes.
        changes = [{**change, "episode": episode["episode"]} for change in self.microscope.tip_changes()]
        if changes:
            episode["record"]["simulated_tip_changes"] = changes
            for change in changes:
                self._emit("message", text=f"simulated microscope: the apex changed before this episode (now turned "
                                           f"{change['turn_degrees']:g}°, strength {change['strength']:.3g}); the agent "
                                           f"was not told; discard the episode at a pause if you would at the microscope")

    def _abandon_episode(self) -> None:
        """Forget an episode that is not saved: the agent returns to its last saved state."""
        if self._episode is not None:
            self.agent.load_state_dict(self.memory.agent_state)
        self._episode = None

    def _reset_after_outcome(self) -> None:
        self._go(State.RESET)

    def _reset(self) -> None:
        self.microscope.positioner.return_to_origin()
        self._go(State.TRAIN)

    def _train(self) -> None:
        self.agent.end_episode()
        self.agent.train()
        record = self._episode["record"]
        finished = record["outcome"] == "success" or record["episode"] >= self.max_episodes
        if record["episode"] in VALUE_SNAPSHOT_EPISODES or finished:
            record["value_snapshot_params"] = [round(v, 7) for v in self.agent.snapshot(0)]
        self._save_episode(record, finished)
        if finished:
            self._go(State.DONE)
        elif not self._pause_if_requested():
            self._go(State.APPROACH)

    def _save_episode(self, record: dict[str, Any], finished: bool) -> None:
        """Save the episode and the trained agent as one generation; then, and only then, report the episode.

        If the save does not happen (an interrupt, a full disk), the memory is as it was before the
        episode, so that the summary counts what the profile holds and a resume runs the episode again.
        """
        experiment = self.experiment
        before = (dict(experiment), self.memory.agent_state)
        if finished:
            experiment["state"] = "success" if record["outcome"] == "success" else "limit"
            experiment["ended"] = now_iso()
            experiment["n"] = record["episode"] if record["outcome"] == "success" else None
        self.memory.episodes.append(record)
        self.memory.agent_state = self.agent.state_dict()
        saved = False
        try:
            with deferred():  # no signal's exception can come between the save and knowing it happened
                self.store.save(self.memory)
                saved = True
        finally:
            if saved:
                self._episode = None
                self._emit("episode", record=record)
            else:
                self.memory.episodes.pop()
                experiment.clear()
                experiment.update(before[0])
                self.memory.agent_state = before[1]

    def _paused(self) -> None:
        self.microscope.positioner.return_to_origin()
        self.interrupts.take()  # a Ctrl-C on the way here asks for the pause we are in
        last = self.memory.episodes[-1] if self.memory.episodes else None
        if last is not None and last["experiment"] != self.experiment["number"]:
            last = None
        with self.interrupts.waiting():  # the tip is at the origin: a stop signal need not wait for the answer
            choice = self.operator.choose(self.pause_reason, last)
        if choice == "resume":
            self._go(State.APPROACH)
        elif choice == "discard" and last is not None:
            self.memory = self.store.step_back()
            self.agent.load_state_dict(self.memory.agent_state)
            self._emit("message", text=f"discarded episode {last['episode']}; the agent is as it was before it")
            self._go(State.APPROACH)
        else:
            self.stop_reason = self.pause_reason if choice == "quit" else f"{self.pause_reason}; nothing to discard"
            self._go(State.STOPPED)


def new_experiment(memory: TipMemory) -> dict[str, Any]:
    """Open the next experiment (molecule) of a tip."""
    number = (memory.experiments[-1]["number"] + 1) if memory.experiments else 1
    experiment = {"number": number, "state": "running", "started": now_iso(), "ended": None, "n": None,
                  "confirmation": None}
    memory.experiments.append(experiment)
    return experiment
