"""The simulate job: runs split into shards, computed in parallel or not, with the same results."""

import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import Agent, AgentConfig
from nanofab_cli.simulation import job
from nanofab_cli.simulation.pretrained import FirstSuccess
from nanofab_cli.simulation.runner import simulate_variant

QUICK = dict(tip_strength=2.5, max_episodes=5)


def records(outcome):
    return [[(r.run, r.n, r.episode_lengths, r.ruptures) for r in v.runs] for v in outcome.results]


def test_every_run_is_in_exactly_one_shard():
    settings = job.SimulateSettings(runs=7, agent="all", shards=3)
    shards = job.shards_of(settings)
    assert len(shards) == 4 * 3
    for variant in settings.variants:
        ids = sorted(i for s in shards if s.variant == variant for i in s.run_ids(7))
        assert ids == list(range(7))
    assert len({s.seed(0) for s in shards if s.variant == "both"}) == 3  # each shard its own random stream
    assert job.shards_of(job.SimulateSettings(runs=1, shards=4)) == [job.Shard("both", 0, 1)]


def test_results_do_not_depend_on_the_cores_that_computed_them(monkeypatch):
    settings = job.SimulateSettings(runs=4, seed=5, **QUICK)
    tip = job.simulated_tip(settings)
    parallel = job.run(settings, tip)
    monkeypatch.setattr(job.os, "cpu_count", lambda: 1)
    sequential = job.run(settings, tip)
    assert records(parallel) == records(sequential)
    assert [r.run for r in parallel.results[0].runs] == [0, 1, 2, 3]
    assert parallel.results[0].showcase.run == 0


def test_one_shard_is_the_plain_batched_run_with_the_users_seed():
    settings = job.SimulateSettings(runs=3, seed=2, shards=1, **QUICK)
    tip = job.simulated_tip(settings)
    direct = simulate_variant("both", TipBatch.of(SimulatedTip(strength=2.5), 3), max_episodes=5, seed=2)
    assert records(job.run(settings, tip))[0] == [(r.run, r.n, r.episode_lengths, r.ruptures) for r in direct.runs]


def test_the_kept_pretrained_agent_is_the_earliest_success_whatever_order_shards_report_in():
    def agent_after(episodes):
        agent = Agent(AgentConfig(), 1)
        agent.episodes = torch.tensor([episodes])
        return agent

    keeper = FirstSuccess()
    keeper(4, agent_after(9))
    keeper(1, agent_after(3))
    keeper(0, agent_after(3))
    keeper(2, agent_after(5))
    assert keeper.run == 0 and int(keeper.agent.episodes[0]) == 3


def test_paper_target_setting_reaches_every_shards_agents(monkeypatch):
    seen = []

    def recording(*args, base_config=None, **kwargs):
        seen.append(base_config.bounded_target)
        return simulate_variant(*args, base_config=base_config, **kwargs)

    monkeypatch.setattr(job, "simulate_variant", recording)
    monkeypatch.setattr(job.os, "cpu_count", lambda: 1)  # in this process, where the recorder is
    for bounded in (False, True):
        settings = job.SimulateSettings(runs=2, seed=3, shards=2, bounded_target=bounded, **QUICK)
        outcome = job.run(settings, job.simulated_tip(settings))
        assert outcome.settings.as_dict()["bounded_target"] is bounded
    assert seen == [False, False, True, True]


# --- a worker dies with its parent: the kernel's parent-death signal (Linux), and the portable orphan check

_WORKER = """
import os, sys, time
from nanofab_cli.simulation import job
if {only_polling}:
    sys.platform = "not-linux"  # no prctl: the orphan check alone
else:
    job.ORPHAN_CHECK_INTERVAL_S = 1000.0  # the kernel's signal alone
job._die_with_parent(int(sys.argv[1]))
print(os.getpid(), flush=True)
time.sleep(60)
"""

_PARENT = """
import subprocess, sys, time
worker = subprocess.Popen([sys.executable, "-c", sys.argv[1], str(__import__("os").getpid())], stdout=sys.stdout)
time.sleep(60)
"""


def _gone(pid):
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")  # a zombie computes nothing; whoever adopted it reaps it when it likes


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; prctl is Linux's")
@pytest.mark.parametrize("only_polling", [False, True], ids=["parent-death-signal", "orphan-check"])
def test_a_worker_ends_within_a_second_or_two_of_its_parents_sigkill(only_polling):
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, _WORKER.format(only_polling=only_polling)],
                              stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        assert not _gone(worker)
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 2.0
        while not _gone(worker) and time.monotonic() < deadline:
            time.sleep(0.02)
        alive = not _gone(worker)
        if alive:
            os.kill(worker, signal.SIGKILL)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    assert not alive, "the worker outlived its parent"


def test_a_worker_whose_parent_is_already_gone_exits_at_once():
    code = subprocess.run([sys.executable, "-c", "from nanofab_cli.simulation import job; job._die_with_parent(-1); "
                           "print('still here')"], capture_output=True, text=True, timeout=60)
    assert code.returncode == 1 and code.stdout == ""
