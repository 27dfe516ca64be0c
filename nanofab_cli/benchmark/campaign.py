"""A benchmark campaign, the `simulate` command's work: settings in, shard tasks to an executor, results out.

Each agent variant's runs are split into shard tasks and handed to an executor.

The settings are checked where they enter (`SimulateSettings`); the tips they describe are made once
(`campaign_tips`): one tip for every run (`simulated_tip`: the reference trajectory, transformed, with its
strength), or, with `tips = "population"`, each run's own tip drawn from ranges (`PopulationTips`,
`drivers/simulated/population.py`); the runs of every variant become shard tasks (`shard_tasks`, see `shards.py`), which
an executor computes: the local process pool (`pool.py`), or this process, one after another, when a
pretrained agent is to be kept (`shards.InProcess`). Their results are merged per variant.
"""

from __future__ import annotations

import math
import os
import stat
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from drivers.signals import stop_signals
from drivers.simulated.corridor import load_trajectory
from drivers.simulated.nonstationary import Nonstationarity
from drivers.simulated.population import DrawnTip, TipRanges, draw_tip, load_ranges
from drivers.simulated.tip import SimulatedTip
from nanofab_cli.agent import VARIANTS, kinds
from nanofab_cli.agent.kinds import Q_NETWORK

from nanofab_cli.files import nearest_existing, write_test_problem
from nanofab_cli.benchmark import capacity
from nanofab_cli.benchmark.pool import LocalPool, StopOnSignal
from nanofab_cli.benchmark.results import episode_statistics, results_document, write_json_atomically
from nanofab_cli.benchmark.runner import Progress, VariantResult
from nanofab_cli.benchmark.shards import Executor, InProcess, Shard, ShardTask, merge

FIG_2D_VARIANTS = Q_NETWORK.variants
"""`simulate --agent all`: the four variants of the paper's Q-agent that Fig. 2D compares."""


MAX_RUNS_PER_SHARD = 2**15
"""The environment model tags each lattice key with its run's row in 15 bits (`agent.lattice.key`)."""

RUN_SHARDS = 2
"""The runs of each variant are split into this many shards, computed in parallel on up to as many cores.

Each shard is one batched computation on one thread with its own random stream, so the results depend
only on the seed and the shard count: never on the machine's cores or on what else it is running."""


TIPS = ("single", "population")
"""What `--tips` may name besides a ranges file (which means "population", from that file's ranges)."""

SINGLE_TIP_OPTIONS = {"--turn": "turn_degrees", "--mirror": "mirror", "--bend": "bend_degrees",
                      "--steepness": "steepness", "--tip-strength": "tip_strength"}
"""The options that describe the single tip, and their settings."""

AGENT_SETTINGS = ("bounded_target",)
"""The settings of a simulation that a kind of agent may take as options (each kind names its own in
`AgentKind.settings`, and is given only those: `AgentKind.options_of`)."""


@dataclass(frozen=True)
class SimulateSettings:
    runs: int = 80
    agent: str = "both"
    trajectory: Path | None = None
    tip_strength: float = 1.0
    max_episodes: int = 150
    seed: int = 0
    shards: int = RUN_SHARDS
    bounded_target: bool | None = None
    """False: the Q-agents train on the paper's Expected-SARSA target, unclipped; True: clipped (see
    AgentConfig); None, unless a user gives one: each variant's own default (`config.variant_config`)."""
    turn_degrees: float = 0.0
    """The single tip's trajectory turned about z (`SimulatedTip.turn_degrees`); so are the next three."""
    mirror: bool = False
    bend_degrees: float = 0.0
    steepness: float = 1.0
    tips: str = "single"
    """"single": every run lifts with the tip the fields above describe; "population": each run its own, drawn."""
    tip_ranges: Path | None = None
    """The YAML file of the population's ranges; None: the documented defaults (`population.TipRanges`)."""
    tip_changes: float = 0.0
    """The probability that a run's apex changes before an episode (`nonstationary.TipChanges`); 0: never."""
    drift: float = 0.0
    """How fast a run's true tip drifts from the commanded one, Å per step (`nonstationary.Drift`); 0: not at all."""
    pretrain_tips: int | None = None
    """K: ONE agent lifts the population's tips of runs 0..K-1 in turn (`pretrained.pretrain`); runs is then K."""
    agent_options: tuple[tuple[str, Any], ...] = ()
    """Settings of the agents' configuration by name (`simulate --agent-option NAME=VALUE`), each given once, as
    text or as values; kept typed, as the kind of the variants takes them (`AgentKind.parse_options`)."""

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"--runs must be at least 1, got {self.runs}")
        if self.max_episodes < 1:
            raise ValueError(f"--max-episodes must be at least 1, got {self.max_episodes}")
        if not (math.isfinite(self.tip_strength) and self.tip_strength > 0):
            raise ValueError(f"--tip-strength must be a finite positive number, got {self.tip_strength}")
        if self.shards < 1:
            raise ValueError(f"--shards must be at least 1, got {self.shards}")
        if not 0 <= self.seed < 2**63:  # torch's and numpy's generators take 0 to 2**63 - 1 alike
            raise ValueError(f"--seed must lie from 0 to 2**63 - 1, got {self.seed}")
        if not (math.isfinite(self.turn_degrees) and math.isfinite(self.bend_degrees)):
            raise ValueError(f"--turn and --bend must be finite angles, got {self.turn_degrees}, {self.bend_degrees}")
        if not (math.isfinite(self.steepness) and self.steepness > 0):
            raise ValueError(f"--steepness must be a finite positive number, got {self.steepness}")
        if self.tips not in TIPS:
            raise ValueError(f"--tips must be one of {', '.join(TIPS)} or a ranges file, got {self.tips!r}")
        if self.tips == "single" and self.tip_ranges is not None:
            raise ValueError("a tip ranges file describes a population: give it as --tips FILE")
        if self.tips == "population" and self.single_tip_options():
            # The transforms describe one tip; a population's tips are drawn from ranges (a --tips FILE).
            raise ValueError(f"{', '.join(self.single_tip_options())} describe the single tip and cannot be combined "
                             f"with --tips population; give their ranges in a --tips FILE")
        self.nonstationarity()  # a probability outside 0-1 or a drift out of bounds is refused here, in its words
        if self.agent != "all" and self.agent not in VARIANTS:
            raise ValueError(f"unknown agent {self.agent!r}; choose one of {', '.join(VARIANTS)} or all")
        if self.pretrain_tips is not None:
            self._check_pretraining()
        if self.agent_options:
            self._check_agent_options()

    def _check_agent_options(self) -> None:
        """Each agent option named once and taken by every variant of the campaign (the same kind), typed."""
        given: dict[str, Any] = {}
        for pair in self.agent_options:
            if not (isinstance(pair, tuple) and len(pair) == 2 and isinstance(pair[0], str)):
                raise ValueError(f"an agent option is a NAME=VALUE pair, found {pair!r:.60}")
            name, value = pair
            if name in given:
                raise ValueError(f"--agent-option {name} is given twice; give each setting once")
            given[name] = value
        typed: dict[str, Any] = {}
        for variant in self.variants:
            typed = kinds.of_variant(variant).parse_options(variant, given)
        object.__setattr__(self, "agent_options", tuple(typed.items()))

    def _check_pretraining(self) -> None:
        """--pretrain-tips K: one variant's one agent over K tips of a population, which are the tips of runs 0..K-1."""
        if self.pretrain_tips < 1:
            raise ValueError(f"--pretrain-tips must be at least 1, got {self.pretrain_tips}")
        if self.tips != "population":
            raise ValueError("--pretrain-tips lifts the tips of a population: give --tips population or a ranges FILE")
        if self.agent == "all":
            raise ValueError("--pretrain-tips trains one agent: give a single --agent variant, not all")
        if self.runs != self.pretrain_tips:
            raise ValueError(f"--pretrain-tips {self.pretrain_tips} lifts the tips of runs 0..{self.pretrain_tips - 1} "
                             f"with one agent, so it cannot be combined with --runs {self.runs}")
        if self.shards != 1:
            raise ValueError("--pretrain-tips trains one agent in one batch, so it cannot be combined with --shards")

    def check_capacity(self) -> None:
        """Refuse more runs than the machine's available memory can hold, or than one shard can tag.

        Checked just before the work (`simulate` does), not on construction, so that settings do not
        depend on what else the machine is running."""
        problem = capacity.runs_problem(capacity.Plan(self.runs, self.variants, self.max_episodes, self.shards,
                                                      self.agent_settings()))
        if problem:
            raise ValueError(problem)
        per_shard = -(-self.runs // min(self.shards, self.runs))
        if per_shard > MAX_RUNS_PER_SHARD:
            raise ValueError(f"--runs {self.runs} in {self.shards} shard(s) is {per_shard} runs per shard, more than "
                             f"{MAX_RUNS_PER_SHARD}; use more --shards")

    def agent_settings(self) -> tuple[tuple[str, Any], ...]:
        """The settings that agents may take, as (name, value) pairs, for the shards and the memory plan (data that
        crosses into worker processes); a kind takes its own, a value None is not given (each variant's default)."""
        return tuple((name, getattr(self, name)) for name in AGENT_SETTINGS) + self.agent_options

    def nonstationarity(self) -> Nonstationarity | None:
        """How the runs' tips change and drift, None if they do not (both 0)."""
        return Nonstationarity.of(self.tip_changes, self.drift, self.seed)

    def single_tip_options(self) -> list[str]:
        """The options of the single tip set to other than their defaults, as the user wrote them."""
        defaults = SimulateSettings.__dataclass_fields__
        return [option for option, name in SINGLE_TIP_OPTIONS.items() if getattr(self, name) != defaults[name].default]

    @property
    def variants(self) -> tuple[str, ...]:
        return FIG_2D_VARIANTS if self.agent == "all" else (self.agent,)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["trajectory"] = None if self.trajectory is None else str(self.trajectory)
        d["tip_ranges"] = None if self.tip_ranges is None else str(self.tip_ranges)
        # Recorded only where given, so that a campaign without them writes what it wrote before they existed
        # (the shipped pretrained agents' settings among it).
        d.pop("agent_options")
        if self.agent_options:
            d["agent_options"] = dict(self.agent_options)
        return d


def simulated_tip(settings: SimulateSettings) -> SimulatedTip:
    """The single tip the settings describe: the built-in or the user's recorded trajectory, transformed, and its strength."""
    return SimulatedTip.load(settings.trajectory, settings.tip_strength, turn_degrees=settings.turn_degrees,
                             mirror=settings.mirror, bend_degrees=settings.bend_degrees, steepness=settings.steepness)


@dataclass(frozen=True)
class PopulationTips:
    """Each run's own tip, drawn from the ranges with the run's own stream (`population.draw_tip`), in run order."""

    ranges: TipRanges
    drawn: tuple[DrawnTip, ...]

    def of_runs(self, runs: Sequence[int]) -> tuple[SimulatedTip, ...]:
        """The tips of the runs `runs`, in that order."""
        return tuple(self.drawn[run].tip for run in runs)

    def record(self) -> dict[str, Any]:
        """What a results file keeps of the population: its ranges, and every run's tip and refused draws."""
        return {"ranges": self.ranges.as_dict(), "tips": [{"run": run, **d.record()} for run, d in enumerate(self.drawn)]}

    @property
    def redraws(self) -> int:
        """Drawn tips refused as unsolvable, over all the runs."""
        return sum(d.redraws for d in self.drawn)


def population_tips(settings: SimulateSettings) -> PopulationTips:
    """Every run's tip of the population the settings describe (drawn once; a run's tip is of its number and the seed).

    Raises population.TipRangesError for a ranges file that cannot be used, TrajectoryError for a trajectory,
    and population.UnsolvableRangesError when a run finds no tip the lattice can lift.
    """
    ranges = TipRanges() if settings.tip_ranges is None else load_ranges(settings.tip_ranges)
    reference = None if settings.trajectory is None else load_trajectory(settings.trajectory)
    return PopulationTips(ranges, tuple(draw_tip(ranges, settings.seed, run, reference) for run in range(settings.runs)))


def campaign_tips(settings: SimulateSettings) -> SimulatedTip | PopulationTips:
    """The tips of the campaign: the single tip, or the population's tips of every run."""
    return population_tips(settings) if settings.tips == "population" else simulated_tip(settings)


def check_writable(path: Path) -> None:
    """Refuse, before any work, a results path that could not be written at the end: a real write is tried.

    The results are written to a temporary file beside `path` and renamed into place, creating missing
    folders; so `path` must be a regular file or new, and a temporary file is written, synced and
    removed in its nearest existing folder. A disk that fills up during the run is still possible:
    then `simulate` writes the results elsewhere (`results.write_results_elsewhere`).
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:  # a path through a file ("a/file/r.json"), a loop of links
        raise ValueError(f"{path}: cannot be written ({exc.strerror or exc.__class__.__name__})") from None
    if mode is not None and not stat.S_ISREG(mode):
        kind = "a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "a device or special file"
        raise ValueError(f"{path}: is {kind}, not a results file")
    folder = nearest_existing(path.parent)
    if not folder.is_dir():
        raise ValueError(f"{path}: cannot be written: {folder} is not a folder")
    problem = write_test_problem(folder)
    if problem is not None:
        raise ValueError(f"{path}: cannot be written: a test file could not be written in {folder} ({problem})")


@dataclass
class SimulationOutcome:
    settings: SimulateSettings
    results: list[VariantResult] = field(default_factory=list)
    wall_time_s: float = 0.0
    saved_agent: bool | None = None
    population: PopulationTips | None = None
    """The runs' tips, when each run had its own (recorded in the results file)."""

    def table_rows(self) -> list[tuple[str, dict[str, Any], float]]:
        return [(r.variant, episode_statistics([run.n for run in r.runs]), r.wall_time_s) for r in self.results]

    def document(self) -> dict[str, Any]:
        doc = results_document(self.results, self.settings.as_dict())
        doc["wall_time_s"] = round(self.wall_time_s, 3)
        if self.population is not None:
            doc["population"] = self.population.record()
        model = self.settings.nonstationarity()
        if model is not None:
            doc["nonstationarity"] = model.record()
        return doc

    def save(self, path: Path) -> None:
        write_json_atomically(path, self.document())


def shards_of(settings: SimulateSettings) -> list[Shard]:
    """How the runs of every variant are split: `settings.shards` shards each (fewer if there are fewer runs)."""
    count = min(settings.shards, settings.runs)
    return [Shard(v, i, count) for v in settings.variants for i in range(count)]


def shard_tasks(settings: SimulateSettings, tip: SimulatedTip | PopulationTips) -> list[ShardTask]:
    """The shards of the settings as tasks, for any executor, in the order of `shards_of`.

    A single tip goes to every task; a population's tips go each to the task of its run."""
    tasks = []
    for shard in shards_of(settings):
        runs = tuple(shard.run_ids(settings.runs))
        tips = tip.of_runs(runs) if isinstance(tip, PopulationTips) else tip
        tasks.append(ShardTask(shard.variant, runs, shard.seed(settings.seed), settings.max_episodes,
                               settings.agent_settings(), tips, settings.nonstationarity()))
    return tasks


class _ProgressOfShards:
    """Adds up the progress of a variant's shards into the progress of the variant."""

    def __init__(self, on_progress: Callable[[Progress], None] | None, runs: int):
        self.on_progress, self.runs = on_progress, runs
        self.latest: dict[int, Progress] = {}

    def __call__(self, number: int, p: Progress) -> None:
        """The latest progress of task `number`."""
        if self.on_progress is None:
            return
        self.latest[number] = p
        mine = [q for q in self.latest.values() if q.variant == p.variant]
        self.on_progress(Progress(p.variant, max(q.episode for q in mine), sum(q.finished for q in mine),
                                  sum(q.successes for q in mine), self.runs))


def run(
    settings: SimulateSettings,
    tip: SimulatedTip | PopulationTips,
    on_progress: Callable[[Progress], None] | None = None,
    save_agent_to: Path | None = None,
) -> SimulationOutcome:
    """Every requested variant, its runs in `settings.shards` shards, computed in parallel where cores allow.

    `tip` is the campaign's tips (`campaign_tips`): one for every run, or each run's own.

    With `save_agent_to`, the first run to succeed is written there as a pretrained agent (P-agent);
    the shards then run one after another in this process, with the same results. With
    `settings.pretrain_tips`, one agent lifts the population's tips in turn instead (`pretrained.run_pretraining`).

    Any stop signal (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT) while the runs are computed stops them, the
    worker processes with them, and raises drivers.signals.Stopped: nothing is written.
    """
    from nanofab_cli.benchmark.pretrained import FirstSuccess, run_pretraining, save_agent

    if settings.pretrain_tips is not None:
        return run_pretraining(settings, tip, on_progress, save_agent_to)
    started = time.perf_counter()
    outcome = SimulationOutcome(settings, population=tip if isinstance(tip, PopulationTips) else None)
    keeper = FirstSuccess() if save_agent_to is not None else None
    tasks = shard_tasks(settings, tip)
    progress = _ProgressOfShards(on_progress, settings.runs)
    workers = min(len(tasks), os.cpu_count() or 1)
    stop = StopOnSignal()
    executor: Executor = LocalPool(workers, stop) if workers > 1 and keeper is None else InProcess(on_success=keeper)
    with stop_signals(stop):
        parts = executor.run(tasks, progress)
    outcome.results = [
        merge(variant, [part for task, part in zip(tasks, parts) if task.variant == variant])
        for variant in settings.variants
    ]
    outcome.wall_time_s = time.perf_counter() - started
    if keeper is not None:
        outcome.saved_agent = save_agent(save_agent_to, keeper, settings.as_dict())
    return outcome
