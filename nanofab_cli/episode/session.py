"""The `lift` job: open the tip's memory, open the microscope, run one experiment, keep everything."""

from __future__ import annotations

import contextlib
import copy
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from drivers.factory import SimulatedStation, open_microscope
from drivers.simulated.nonstationary import Nonstationarity
from drivers.simulated.tip import SimulatedTip
from nanofab_cli.agent import kinds
from nanofab_cli.episode.detection import Calibration
from nanofab_cli.episode.engine import (
    DEFAULT_MAX_EPISODES,
    Event,
    Interrupts,
    LiftEngine,
    LiftSummary,
    Operator,
    new_experiment,
)
from nanofab_cli.profile_schema import SNAPSHOT_FIELD
from nanofab_cli.store import ProfileError, TipMemory, TipStore, load_pretrained, load_pretrained_of_any_kind

log = logging.getLogger(__name__)

AGENT_ORIGINS = ("pretrained", "fresh")


class MemoryExistsError(ProfileError):
    """The tip has a memory and the request would replace it without confirmation."""


@dataclass(frozen=True)
class LiftRequest:
    tip: str
    profiles_root: Path
    agent: str | None = None
    """None: continue the tip's memory (or start fresh); 'pretrained' (P-agent) or 'fresh' (R-agent)."""
    replace_memory: bool = False
    station: Path | None = None
    trajectory: Path | None = None
    tip_strength: float = 1.0
    turn_degrees: float = 0.0
    """The simulated microscope's tip: its trajectory turned about z (SimulatedTip); so are the next three."""
    mirror: bool = False
    bend_degrees: float = 0.0
    steepness: float = 1.0
    seed: int = 0
    max_episodes: int = DEFAULT_MAX_EPISODES
    log_path: Path | None = None
    dry_run: bool = False
    tip_changes: float = 0.0
    """The simulated microscope's tip: the probability that its apex changes before an episode (nonstationary.py)."""
    drift: float = 0.0
    """The simulated microscope's tip: how fast the true tip drifts from the commanded one, Å per step."""
    agent_kind: str | None = None
    """The kind of a new memory's agent (agent/kinds.py); None: the tip's own kind, or the paper's Q-agent for a
    new tip. A tip keeps its kind: another is given to it only with --agent and --replace-memory."""

    def simulated_microscope_options(self) -> list[str]:
        """The options of the simulated microscope set to other than their defaults, as the user wrote them."""
        defaults = LiftRequest.__dataclass_fields__
        return [option for option, name in SIMULATED_MICROSCOPE_OPTIONS.items()
                if getattr(self, name) != defaults[name].default]

    def nonstationarity(self) -> Nonstationarity | None:
        """How the simulated microscope's tip changes and drifts (run 0 of the seed's streams); None if not at all."""
        return Nonstationarity.of(self.tip_changes, self.drift, self.seed)


SIMULATED_MICROSCOPE_OPTIONS = {
    "--trajectory": "trajectory", "--tip-strength": "tip_strength", "--turn": "turn_degrees", "--mirror": "mirror",
    "--bend": "bend_degrees", "--steepness": "steepness", "--tip-changes": "tip_changes", "--drift": "drift",
}
"""The options that describe the simulated microscope's tip, and their fields."""


def starting_memory(tip: str, origin: str, seed: int, kind: str | None = None) -> TipMemory:
    """A tip memory from the shipped pretrained agent of `kind` (P-agent) or a fresh agent of `kind` (R-agent), seeded.

    Without a kind: the pretrained agent found at the pretrained path, of whatever kind it is, or a fresh Q-agent.

    What the pretrained agent knew came from another tip: it is marked inherited, and its random
    generator starts from this tip's seed."""
    if origin == "pretrained":
        pretrained = load_pretrained(kind) if kind is not None else load_pretrained_of_any_kind()
        agent = kinds.get(pretrained.agent_kind).from_state(pretrained.agent_state)
        agent.reseed(seed)
        agent.mark_inherited()
        return TipMemory(tip=tip, agent_state=agent.state_dict(), agent_kind=agent.kind, origin="pretrained")
    agent = kinds.get(kind or kinds.DEFAULT_KIND).create(runs=1, seed=seed)
    return TipMemory(tip=tip, agent_state=agent.state_dict(), agent_kind=agent.kind, origin="fresh")


class DryRunStore(TipStore):
    """--dry-run: the tip's profile is read, never written; what the run would save is kept in memory only.

    Without it a dry run, whose readings are made up, would train the tip's agent on them and record
    their episodes in its memory.
    """

    def __init__(self, folder: Path, tip: str):
        super().__init__(folder, tip)
        self._saved: list[TipMemory] = []

    def save(self, memory: TipMemory) -> Path:
        self._saved.append(copy.deepcopy(memory))
        return self.folder

    def step_back(self) -> TipMemory:
        if len(self._saved) < 2:
            raise ProfileError(f"{self.folder}: no earlier state of this dry run to return to")
        self._saved.pop()
        return copy.deepcopy(self._saved[-1])


@dataclass
class OpenedTip:
    store: TipStore
    memory: TipMemory
    notes: list[str]
    """What the operator should be told: resumed, replaced, started."""
    calibration: Calibration = Calibration()
    """The tip's calibration (checked as the tip is opened, before any instrument is), or the defaults."""


def open_tip(request: LiftRequest) -> OpenedTip:
    """Lock the tip, load (or create) its memory and open or resume its experiment; saves before returning."""
    store = (DryRunStore if request.dry_run else TipStore).for_tip(request.profiles_root, request.tip)
    store.lock()
    try:
        notes: list[str] = []
        if request.dry_run:
            notes.append(f"dry run: nothing is sent, and the memory of tip {request.tip} is left as it is")
        existing = store.load() if store.exists() else None
        calibration = Calibration.from_dict(store.load_calibration() or {})
        if existing is not None and request.agent is not None and not request.replace_memory:
            episodes = len(existing.episodes)
            raise MemoryExistsError(
                f"tip {request.tip} already has a memory of {episodes} episode(s); "
                f"confirm, or pass --replace-memory to start it from the {request.agent} agent"
            )
        kind = request.agent_kind or (existing.agent_kind if existing is not None else None)
        if existing is not None and request.agent is None and kind != existing.agent_kind:
            raise MemoryExistsError(
                f"tip {request.tip} has a memory of the {existing.agent_kind} agent, and a tip keeps its kind of "
                f"agent; pass --agent fresh --replace-memory to give it a new {kind} agent"
            )
        if existing is None or request.agent is not None:
            origin = request.agent or "fresh"
            memory = starting_memory(request.tip, origin, request.seed, kind)
            if existing is not None:
                memory.episodes, memory.experiments = existing.episodes, existing.experiments
                memory.created = existing.created
                if memory.experiment_in_progress:
                    memory.experiments[-1]["state"] = "abandoned"
                dropped = ""
                if memory.agent_kind != existing.agent_kind:  # the log stays; another kind's snapshots are not ours
                    for record in memory.episodes:
                        record.pop(SNAPSHOT_FIELD, None)
                    dropped = f" (the episode log is kept, without the {existing.agent_kind} agent's snapshots)"
                notes.append(f"tip {request.tip}: memory replaced by the {origin} {memory.agent_kind} agent{dropped}")
            else:
                notes.append(f"tip {request.tip}: new memory from the {origin} {memory.agent_kind} agent")
        else:
            memory = existing
            taken = kinds.get(memory.agent_kind).defaults_taken(memory.agent_state)
            if taken:
                settings = ", ".join(f"{name} = {value}" for name, value in taken.items())
                notes.append(f"tip {request.tip}: its {memory.agent_kind} agent was saved before these settings "
                             f"existed; it goes on with their defaults: {settings}")
        running = memory.experiment_in_progress
        if running is not None:
            done = sum(1 for e in memory.episodes if e["experiment"] == running["number"])
            notes.append(f"tip {request.tip}: resuming experiment {running['number']} at episode {done + 1}")
        else:
            experiment = new_experiment(memory)
            if request.station is None:  # which simulated tip the experiment lifted with
                experiment["settings"] = {"simulated_tip": simulated_tip_record(request)}
            notes.append(f"tip {request.tip}: experiment {experiment['number']} "
                         f"(memory of {len(memory.episodes)} episode(s))")
        store.save(memory)
        return OpenedTip(store, memory, notes, calibration)
    except BaseException:
        store.unlock()
        raise


def station_for(request: LiftRequest):
    """What the factory should open: the station file's instruments, or the simulated microscope."""
    if request.station is not None:
        from drivers.station import load_station  # real instruments: see drivers/station.py

        simulated_only = request.simulated_microscope_options()
        if simulated_only:
            raise ValueError(f"{', '.join(simulated_only)} describe{'s' if len(simulated_only) == 1 else ''} the "
                             f"simulated microscope's tip and cannot be combined with --station; leave "
                             f"{'it' if len(simulated_only) == 1 else 'them'} out at the instruments")
        return load_station(request.station)
    return SimulatedStation(tip=simulated_tip(request), seed=request.seed, nonstationarity=request.nonstationarity())


def simulated_tip(request: LiftRequest) -> SimulatedTip:
    """The simulated microscope's tip the request describes: trajectory, strength and transforms."""
    return SimulatedTip.load(request.trajectory, request.tip_strength, turn_degrees=request.turn_degrees,
                             mirror=request.mirror, bend_degrees=request.bend_degrees, steepness=request.steepness)


def simulated_tip_record(request: LiftRequest) -> dict[str, Any]:
    """What an experiment on the simulated microscope records of its tip (the experiment's settings)."""
    return {"trajectory": None if request.trajectory is None else str(request.trajectory),
            "tip_strength": request.tip_strength, "turn_degrees": request.turn_degrees, "mirror": request.mirror,
            "bend_degrees": request.bend_degrees, "steepness": request.steepness, "seed": request.seed,
            "tip_changes": request.tip_changes, "drift": request.drift}


class StepLog:
    """--log FILE: every step as one JSON line (time, position, action, current, reward, state)."""

    def __init__(self, path: Path, tip: str):
        self.tip = tip
        self.file = open(path, "a", buffering=1)

    def __call__(self, event: Event) -> None:
        if event.kind != "step":
            return
        d = event.data
        line = {"time": time.time(), "tip": self.tip, "experiment": d["experiment"], "episode": d["episode"],
                "step": d["step"], "position": list(d["position"]), "action": d["action"],
                "current": d["current"], "reward": d["reward"], "state": d["outcome"]}
        self.file.write(json.dumps(line) + "\n")

    def close(self) -> None:
        self.file.close()


@contextlib.contextmanager
def run_log(path: Path | None):
    """The drivers' warnings go to the run's folder, beside its audit log, not onto the operator's stderr.

    Without a handler Python prints them on stderr (logging.lastResort), one line each, before the one
    error line the command ends with; that line already says what was lost and which channel is left where.
    """
    if path is None:
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(path, delay=True)  # no file unless there is something to say
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        yield
    finally:
        root.removeHandler(handler)
        handler.close()


def run_lift(
    request: LiftRequest,
    opened: OpenedTip,
    station: Any,
    operator: Operator,
    interrupts: Interrupts,
    observers: list[Callable[[Event], None]],
) -> LiftSummary:
    """One experiment on the microscope; the tip's lock is released and the offsets are at zero after it."""
    import torch

    # One run gains nothing from intra-op threads, and thread hand-offs cost more than these tiny ops.
    torch.set_num_threads(1)
    step_log = StepLog(request.log_path, request.tip) if request.log_path else None
    try:
        run_folder = opened.store.folder / "runs" / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        audit = None if isinstance(station, SimulatedStation) else run_folder / "audit.log"
        with run_log(None if audit is None else run_folder / "lift.log"), \
                open_microscope(station, audit_path=audit, dry_run=request.dry_run) as microscope:
            engine = LiftEngine(
                microscope, opened.store, opened.memory, opened.calibration, operator, interrupts,
                max_episodes=request.max_episodes, observers=observers + ([step_log] if step_log else []),
            )
            summary = engine.run()
        summary.where_left = getattr(microscope, "where_left", None)  # known once it is closed
        return summary
    finally:
        if step_log:
            step_log.close()
        opened.store.unlock()
