"""The `simulate` job: settings in, each agent variant's runs in shards (batched computations), results out."""

from __future__ import annotations

import contextlib
import math
import os
import stat
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from drivers.signals import Stopped, stop_signals
from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import VARIANTS, AgentConfig
from nanofab_cli.files import nearest_existing, write_test_problem
from nanofab_cli.simulation import capacity
from nanofab_cli.simulation.results import episode_statistics, results_document, write_json_atomically
from nanofab_cli.simulation.runner import Progress, VariantResult, simulate_variant


MAX_RUNS_PER_SHARD = 2**15
"""The environment model tags each lattice key with its run's row in 15 bits (`agent.lattice.key`)."""

RUN_SHARDS = 2
"""The runs of each variant are split into this many shards, computed in parallel on up to as many cores.

Each shard is one batched computation on one thread with its own random stream, so the results depend
only on the seed and the shard count: never on the machine's cores or on what else it is running."""


@dataclass(frozen=True)
class SimulateSettings:
    runs: int = 80
    agent: str = "both"
    trajectory: Path | None = None
    tip_strength: float = 1.0
    max_episodes: int = 150
    seed: int = 0
    shards: int = RUN_SHARDS
    bounded_target: bool = True
    """False: the agents train on the paper's Expected-SARSA target, unclipped (see AgentConfig)."""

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
        if self.agent != "all" and self.agent not in VARIANTS:
            raise ValueError(f"unknown agent {self.agent!r}; choose one of {', '.join(VARIANTS)} or all")

    def check_capacity(self) -> None:
        """Refuse more runs than the machine's available memory can hold, or than one shard can tag.

        Checked just before the work (`simulate` does), not on construction, so that settings do not
        depend on what else the machine is running."""
        problem = capacity.runs_problem(capacity.Plan(self.runs, self.variants, self.max_episodes, self.shards,
                                                      self.bounded_target))
        if problem:
            raise ValueError(problem)
        per_shard = -(-self.runs // min(self.shards, self.runs))
        if per_shard > MAX_RUNS_PER_SHARD:
            raise ValueError(f"--runs {self.runs} in {self.shards} shard(s) is {per_shard} runs per shard, more than "
                             f"{MAX_RUNS_PER_SHARD}; use more --shards")

    @property
    def variants(self) -> tuple[str, ...]:
        return VARIANTS if self.agent == "all" else (self.agent,)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["trajectory"] = None if self.trajectory is None else str(self.trajectory)
        return d


def simulated_tip(settings: SimulateSettings) -> SimulatedTip:
    """The tip the settings describe: the built-in trajectory's corridor, or the user's recorded one, and its strength."""
    return SimulatedTip.load(settings.trajectory, settings.tip_strength)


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

    def table_rows(self) -> list[tuple[str, dict[str, Any], float]]:
        return [(r.variant, episode_statistics([run.n for run in r.runs]), r.wall_time_s) for r in self.results]

    def document(self) -> dict[str, Any]:
        doc = results_document(self.results, self.settings.as_dict())
        doc["wall_time_s"] = round(self.wall_time_s, 3)
        return doc

    def save(self, path: Path) -> None:
        write_json_atomically(path, self.document())


@dataclass(frozen=True)
class Shard:
    """Every `count`-th run of one variant, from run `index` on, with its own random stream."""

    variant: str
    index: int
    count: int

    def run_ids(self, runs: int) -> list[int]:
        return list(range(self.index, runs, self.count))

    def seed(self, seed: int) -> int:
        """The shard's seed; one shard keeps the user's seed itself."""
        if self.count == 1:
            return seed
        import numpy as np

        state = np.random.SeedSequence([seed % 2**63, self.index, self.count]).generate_state(1, np.uint64)
        return int(state[0] >> np.uint64(1))


def shards_of(settings: SimulateSettings) -> list[Shard]:
    count = min(settings.shards, settings.runs)
    return [Shard(v, i, count) for v in settings.variants for i in range(count)]


def _run_shard(shard: Shard, settings: SimulateSettings, tip: SimulatedTip, on_progress=None, on_success=None
               ) -> VariantResult:
    """One shard, single-threaded; its records carry the global run numbers."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        run_ids = shard.run_ids(settings.runs)
        success = None if on_success is None else (lambda row, agent: on_success(run_ids[row], agent))
        result = simulate_variant(shard.variant, TipBatch.of(tip, len(run_ids)), settings.max_episodes,
                                  shard.seed(settings.seed), base_config=AgentConfig(bounded_target=settings.bounded_target),
                                  on_progress=on_progress, on_success=success)
    finally:
        torch.set_num_threads(threads)
    for record in result.runs:
        record.run = run_ids[record.run]
    result.showcase.run = run_ids[result.showcase.run]
    return result


_UPDATES = None  # in a worker process: the queue its progress goes to

ORPHAN_CHECK_INTERVAL_S = 0.5
"""How often a worker looks whether its parent is still alive (where the kernel cannot tell it)."""
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _start_worker(updates, parent_pid: int) -> None:
    """A worker dies with its parent, leaves the terminal's stop signals to it, and reports to `updates`.

    Ctrl-C, a closed terminal's SIGHUP and Ctrl-\\'s SIGQUIT reach the whole process group; the parent
    handles them and stops the workers (with SIGTERM, which a worker therefore keeps).
    """
    import signal

    global _UPDATES
    for name in ("SIGINT", "SIGHUP", "SIGQUIT"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    _die_with_parent(parent_pid)
    _UPDATES = updates


def _die_with_parent(parent_pid: int) -> None:
    """End this worker as soon as the process that started it is gone, however it went (SIGKILL included).

    On Linux the kernel sends SIGKILL when the parent dies (PR_SET_PDEATHSIG). Strictly, when the parent's
    *thread* that started the worker ends: the pool's first workers are started by the thread that
    creates the pool (here the one running the shards, which waits for all of them), replacements for a
    worker that died by its maintenance thread, which runs until the pool is closed with no task left or
    terminated; either way no worker is killed while it has work. Elsewhere, and should the parent die
    before the request takes effect, a daemon thread notices that the worker was orphaned (its parent pid
    changes when it is handed to init or a subreaper) and exits.
    """
    import ctypes
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(ctypes.c_int(_PR_SET_PDEATHSIG), ctypes.c_ulong(signal.SIGKILL), ctypes.c_ulong(0),
                       ctypes.c_ulong(0), ctypes.c_ulong(0))
        except (OSError, AttributeError):  # no prctl to call: the thread below still works
            pass
    if os.getppid() != parent_pid:  # the parent died before the kernel was asked to watch it
        os._exit(1)
    threading.Thread(target=_exit_when_orphaned, args=(parent_pid,), name="exit-when-orphaned", daemon=True).start()


def _exit_when_orphaned(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(ORPHAN_CHECK_INTERVAL_S)
    os._exit(1)  # no cleanup: nobody is left to take the results


def _shard_in_worker(shard: Shard, settings: SimulateSettings, tip: SimulatedTip) -> VariantResult:
    return _run_shard(shard, settings, tip, on_progress=lambda p: _UPDATES.put((shard.index, p)))


class _ProgressOfShards:
    """Adds up the progress of a variant's shards into the progress of the variant."""

    def __init__(self, on_progress: Callable[[Progress], None] | None, runs: int):
        self.on_progress, self.runs = on_progress, runs
        self.latest: dict[tuple[str, int], Progress] = {}

    def __call__(self, shard_index: int, p: Progress) -> None:
        if self.on_progress is None:
            return
        self.latest[(p.variant, shard_index)] = p
        mine = [q for (variant, _), q in self.latest.items() if variant == p.variant]
        self.on_progress(Progress(p.variant, max(q.episode for q in mine), sum(q.finished for q in mine),
                                  sum(q.successes for q in mine), self.runs))


class _StopOnSignal:
    """The stop signals while the runs are computed: the first raises Stopped, unless held back for a moment.

    Those that follow, while the workers are being stopped, are only noted.
    """

    def __init__(self):
        self.received: list[int] = []
        self._holding = False
        self._raised = False

    def __call__(self, signum: int) -> None:
        self.received.append(signum)
        if not self._holding:
            self.raise_held()

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """A signal in the block is raised by `raise_held`, not where it arrives."""
        self._holding = True
        try:
            yield
        finally:
            self._holding = False

    def raise_held(self) -> None:
        if self.received and not self._raised:
            self._raised = True
            raise Stopped(self.received[0])


def _run_shards_in_parallel(shards: list[Shard], settings: SimulateSettings, tip: SimulatedTip,
                            progress: _ProgressOfShards, workers: int, stop: _StopOnSignal) -> list[VariantResult]:
    """The shards on `workers` processes; a stop signal stops them all at once, and nothing is written."""
    import multiprocessing
    import queue as queue_module

    context = multiprocessing.get_context("spawn")  # no fork of a process that may hold OpenMP threads
    updates = context.Queue()

    def report_progress() -> None:
        while True:
            try:
                progress(*updates.get_nowait())
            except queue_module.Empty:
                return

    with stop.held():  # a stop signal waits until the pool exists, so that the pool is stopped with it
        pool = context.Pool(workers, initializer=_start_worker, initargs=(updates, os.getpid()))
    try:
        stop.raise_held()
        pending = [pool.apply_async(_shard_in_worker, (shard, settings, tip)) for shard in shards]
        while not all(result.ready() for result in pending):
            report_progress()
            time.sleep(0.2)
        report_progress()
        results = [result.get() for result in pending]
    except BaseException:
        pool.terminate()
        raise
    else:
        pool.close()
    finally:
        pool.join()
    return results


def _merge(variant: str, parts: list[VariantResult]) -> VariantResult:
    """The shards of one variant as one result: runs in order, the showcase of run 0."""
    runs = sorted((record for part in parts for record in part.runs), key=lambda record: record.run)
    showcase = next(part.showcase for part in parts if part.showcase.run == 0)
    return VariantResult(variant, runs, showcase, max(part.wall_time_s for part in parts))


def run(
    settings: SimulateSettings,
    tip: SimulatedTip,
    on_progress: Callable[[Progress], None] | None = None,
    save_agent_to: Path | None = None,
) -> SimulationOutcome:
    """Every requested variant, its runs in `settings.shards` shards, computed in parallel where cores allow.

    With `save_agent_to`, the first run to succeed is written there as a pretrained agent (P-agent);
    the shards then run one after another in this process, with the same results.

    Any stop signal (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT) while the runs are computed stops them, the
    worker processes with them, and raises drivers.signals.Stopped: nothing is written.
    """
    from nanofab_cli.simulation.pretrained import FirstSuccess, save_agent

    started = time.perf_counter()
    outcome = SimulationOutcome(settings)
    keeper = FirstSuccess() if save_agent_to is not None else None
    shards = shards_of(settings)
    progress = _ProgressOfShards(on_progress, settings.runs)
    workers = min(len(shards), os.cpu_count() or 1)
    stop = _StopOnSignal()
    with stop_signals(stop):
        if workers > 1 and keeper is None:
            parts = _run_shards_in_parallel(shards, settings, tip, progress, workers, stop)
        else:
            parts = [
                _run_shard(shard, settings, tip, on_progress=lambda p, i=shard.index: progress(i, p),
                           on_success=keeper)
                for shard in shards
            ]
    outcome.results = [
        _merge(variant, [part for shard, part in zip(shards, parts) if shard.variant == variant])
        for variant in settings.variants
    ]
    outcome.wall_time_s = time.perf_counter() - started
    if keeper is not None:
        outcome.saved_agent = save_agent(save_agent_to, keeper, settings.as_dict())
    return outcome
