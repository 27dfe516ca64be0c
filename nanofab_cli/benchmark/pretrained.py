"""The pretrained agent (the paper's P-agent): the agent of a first success, or one agent carried over many tips.

Two ways make one, both with `simulate --save-agent DIR`, both written by `save_agent` with no times in
them, so that the same command on the same code writes the same bytes:

- `FirstSuccess` keeps the agent of the first run of a campaign to succeed (one corridor);
- `pretrain` (`--pretrain-tips K`) is a pretraining over a population: ONE agent lifts the population's
  tips of runs 0..K-1 in turn, each episode after episode until it succeeds or reaches the episode limit
  (then it moves on, and that is recorded), training after every episode as `lift` does; its memory is
  carried from tip to tip as a memory handed to a new tip at the microscope is (`mark_inherited`: replayed,
  but the environment model's rupture and success positions are the new tip's own). The agent after the
  last tip is the P-agent; each tip's record is its provenance.

It drives agents through the runner's `run_episode` and `LiftingEnvironment` and the `LiftingAgent`
interface only: it knows no agent's insides.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from drivers.simulated.nonstationary import Nonstationarity
from drivers.simulated.population import DrawnTip
from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import kinds
from nanofab_cli.agent.interface import LiftingAgent
from nanofab_cli.benchmark.environment import LiftingEnvironment
from nanofab_cli.benchmark.runner import (SNAPSHOT_EPISODES, Progress, RunRecord, ShowcaseRun, VariantResult,
                                          _record, run_episode)
from nanofab_cli.store import TipMemory, save_pretrained


class FirstSuccess:
    """Keeps the agent of the first run to succeed (the earliest episode; the lowest run among equals).

    Shards report their successes one shard after another, so the order of the calls decides nothing.
    """

    def __init__(self) -> None:
        self.run: int | None = None
        self.agent: LiftingAgent | None = None
        self._rank: tuple[int, int] | None = None

    def __call__(self, run: int, agent: LiftingAgent) -> None:
        rank = (int(agent.episodes[0]), run)
        if self._rank is None or rank < self._rank:
            self.run, self.agent, self._rank = run, agent, rank


def save_agent(folder: Path, keeper: FirstSuccess, settings: dict[str, Any]) -> bool:
    """Train the kept agent once more on its success (as `lift` does) and write it as a profile; False if none."""
    if keeper.agent is None:
        return False
    keeper.agent.train()
    provenance = {
        "number": 0,
        "state": "success",
        "n": int(keeper.agent.episodes[0]),
        "started": None,
        "ended": None,  # no times: the same command on the same code writes the same bytes
        "source": f"nanofab simulate, run {keeper.run}",
        "settings": settings,
        "confirmation": None,
    }
    _write(folder, keeper.agent, [provenance])
    return True


def _write(folder: Path, agent: LiftingAgent, experiments: list[dict[str, Any]]) -> None:
    memory = TipMemory(tip="pretrained", agent_state=agent.state_dict(), agent_kind=agent.kind,
                       experiments=experiments, origin="pretrained", created=None)
    save_pretrained(Path(folder), memory)


# -- a pretraining over the tips of a population -----------------------------------------------------------


@dataclass
class Pretraining:
    """One agent's pretraining: its record on each tip, in the order lifted, and the agent after the last."""

    agent: LiftingAgent
    result: VariantResult
    """Each tip's record as a run's (run = the tip's number), and the showcase of the first tip."""

    @property
    def successes(self) -> int:
        return sum(record.n is not None for record in self.result.runs)


def pretrain(variant: str, tips: Sequence[SimulatedTip], max_episodes: int, seed: int,
             agent_options: Mapping[str, Any] | None = None,
             on_progress: Callable[[Progress], None] | None = None,
             nonstationarity: Nonstationarity | None = None) -> Pretraining:
    """One agent of `variant` (runs = 1, seeded) lifts `tips` in turn, each until it succeeds or max_episodes.

    With `nonstationarity`, tip number i changes and drifts as run i of a campaign would (its own stream).

    It trains after every episode, a success included (as `lift` does), so the agent returned has
    trained on its last episode. On one torch thread, as a shard is (`shards.run_shard`), so that it
    does not depend on how threaded kernels split their sums.
    """
    import torch

    if not tips:
        raise ValueError("a pretraining needs at least one tip")
    started = time.perf_counter()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        agent = kinds.of_variant(variant).create(variant, 1, seed=seed, options=agent_options)
        records = [RunRecord(run=number) for number in range(len(tips))]
        showcase = ShowcaseRun(run=0)
        for number, tip in enumerate(tips):
            agent.mark_inherited()  # what it knows came from the tips before: as a P-agent given to a new tip
            batch = TipBatch.of(tip, 1) if nonstationarity is None else TipBatch.changing([tip], [number], nonstationarity)
            environment = LiftingEnvironment(batch)
            if batch.histories is not None:
                records[number].tip_changes = batch.histories[0].changes
            for episode in range(1, max_episodes + 1):
                ended = run_episode(environment, agent)
                agent.end_episode()
                _record(episode, ended, [number], records, showcase)
                agent.train()
                if number == showcase.run and episode in SNAPSHOT_EPISODES:
                    showcase.snapshots.append({"episode": episode, "params": agent.snapshot(0)})
                success = bool(ended.success[0])
                if on_progress is not None:
                    finished = number + int(success or episode == max_episodes)
                    on_progress(Progress(variant, episode, finished, sum(r.n is not None for r in records), len(tips)))
                if success:
                    break
    finally:
        torch.set_num_threads(threads)
    return Pretraining(agent, VariantResult(variant, records, showcase, time.perf_counter() - started))


def tip_provenance(number: int, record: RunRecord, drawn: DrawnTip, max_episodes: int) -> dict[str, Any]:
    """A tip's record in the P-agent's profile, as an experiment: its state, n, episodes and the tip drawn."""
    return {
        "number": number,
        "state": "success" if record.n is not None else "limit",
        "n": record.n,
        "started": None,
        "ended": None,  # no times: the same command on the same code writes the same bytes
        "source": f"nanofab simulate --pretrain-tips: the population's tip of run {number}",
        "settings": None,
        "confirmation": None,
        "episodes": len(record.episode_lengths),
        "ruptures": len(record.ruptures),
        "max_episodes": max_episodes,
        "tip": drawn.record(),
    }


def save_pretraining(folder: Path, pretraining: Pretraining, drawn: Sequence[DrawnTip],
                     settings: dict[str, Any], max_episodes: int) -> None:
    """Write the pretrained agent: the command's settings with the first tip, every tip's record after it."""
    experiments = [tip_provenance(number, record, tip, max_episodes)
                   for number, (record, tip) in enumerate(zip(pretraining.result.runs, drawn, strict=True))]
    experiments[0]["settings"] = settings
    _write(folder, pretraining.agent, experiments)


def run_pretraining(settings, tips, on_progress: Callable[[Progress], None] | None = None,
                    save_agent_to: Path | None = None):
    """`simulate --pretrain-tips K`: the pretraining over the population's tips of runs 0..K-1, as an outcome.

    `settings` are the campaign's (`campaign.SimulateSettings`, one variant, runs = K), `tips` its
    population (`campaign.PopulationTips`). With `save_agent_to`, the agent after the last tip is written
    there. A stop signal raises drivers.signals.Stopped, as during a campaign: nothing is written.
    """
    from drivers.signals import stop_signals
    from nanofab_cli.benchmark.campaign import SimulationOutcome
    from nanofab_cli.benchmark.pool import StopOnSignal

    count = settings.pretrain_tips
    with stop_signals(StopOnSignal()):
        pretraining = pretrain(settings.agent, tips.of_runs(range(count)), settings.max_episodes, settings.seed,
                               agent_options=kinds.of_variant(settings.agent).options_of(dict(settings.agent_settings())),
                               on_progress=on_progress,
                               nonstationarity=settings.nonstationarity())
    outcome = SimulationOutcome(settings, [pretraining.result], pretraining.result.wall_time_s, population=tips)
    if save_agent_to is not None:
        save_pretraining(save_agent_to, pretraining, tips.drawn[:count], settings.as_dict(), settings.max_episodes)
        outcome.saved_agent = True
    return outcome
