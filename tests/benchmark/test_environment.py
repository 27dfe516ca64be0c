"""The batched lifting environment: reset chosen runs, step those in an episode, select runs to keep."""

import numpy as np
import pytest
import torch

from drivers import task
from drivers.simulated.corridor import builtin_trajectory, rotate_about_z
from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.benchmark.environment import LiftingEnvironment

UP, UP_PLUS_X, UP_MINUS_X = (task.ACTION_NAMES.index(name) for name in ("up", "up+x", "up-x"))

# A tiny corridor: a reference trajectory 0.3 Å beside the z axis, so that straight up stays in it up to the
# success height, while a lateral step at every step leaves it within a few steps.
STRAIGHT = SimulatedTip(np.array([[0.0, 0.0, 0.0], [-0.3, 0.0, 3.0], [-0.3, 0.0, 30.0]]))


def actions(*per_run):
    return torch.tensor(per_run, dtype=torch.long)


def first_rupture_step(tip, action):
    """The step at which always taking `action` from the origin breaks the bond, by the corridor itself."""
    step = np.array(task.ACTION_STEPS[action])
    for k in range(1, task.SUCCESS_Z_INDEX + 1):
        if not tip.bond_holds(task.to_angstrom(k * step).astype(float)[None])[0]:
            return k
    return None


def test_reset_puts_every_run_at_the_origin_in_an_episode():
    environment = LiftingEnvironment(TipBatch.of(STRAIGHT, 3))
    assert not environment.in_episode.any()  # nothing happens before a reset
    position = environment.reset()
    assert position.shape == (3, 3) and position.dtype == torch.long and not position.any()
    assert environment.in_episode.all()


def test_a_rupture_ends_the_runs_episode_with_its_reward_and_the_others_go_on():
    environment = LiftingEnvironment(TipBatch.of(STRAIGHT, 2))
    environment.reset()
    breaks_at = first_rupture_step(STRAIGHT, UP_PLUS_X)
    assert breaks_at is not None and breaks_at < task.SUCCESS_Z_INDEX
    for k in range(1, breaks_at + 1):
        step = environment.step(actions(UP, UP_PLUS_X))
        assert step.moved.tolist() == [True, True]
        assert step.rupture.tolist() == [False, k == breaks_at]
        assert step.reward.tolist() == pytest.approx([0.01, -1.0 if k == breaks_at else 0.01])
    assert step.terminal.tolist() == [False, True] and not step.success.any()
    assert environment.in_episode.tolist() == [True, False]
    assert step.position[1].tolist() == [breaks_at, 0, breaks_at]


def test_a_run_that_finished_stays_where_its_episode_ended_and_is_not_rewarded():
    environment = LiftingEnvironment(TipBatch.of(STRAIGHT, 2))
    environment.reset()
    breaks_at = first_rupture_step(STRAIGHT, UP_MINUS_X)
    for _ in range(breaks_at):
        environment.step(actions(UP, UP_MINUS_X))
    end = environment.position[1].clone()
    for _ in range(5):
        step = environment.step(actions(UP, UP_PLUS_X))  # whatever it is given
        assert step.position[1].tolist() == end.tolist()
        assert step.moved.tolist() == [True, False]
        assert not step.terminal[1] and step.reward[1] == 0.0


def test_straight_up_succeeds_exactly_at_the_success_height():
    environment = LiftingEnvironment(TipBatch.of(STRAIGHT, 1))
    environment.reset()
    for k in range(1, task.SUCCESS_Z_INDEX + 1):
        step = environment.step(actions(UP))
        assert bool(step.success[0]) == (k == task.SUCCESS_Z_INDEX), k
        assert not step.rupture[0]
    assert step.reward[0] == 1.0 and step.terminal[0] and not environment.in_episode[0]
    assert step.position[0].tolist() == [0, 0, task.SUCCESS_Z_INDEX]
    assert not environment.step(actions(UP)).moved.any()  # its episode is over until the next reset


def test_reset_of_chosen_runs_leaves_the_others_as_they_are():
    environment = LiftingEnvironment(TipBatch.of(STRAIGHT, 3))
    environment.reset()
    breaks_at = first_rupture_step(STRAIGHT, UP_PLUS_X)
    for _ in range(breaks_at):
        environment.step(actions(UP, UP_PLUS_X, UP))
    before = environment.position.clone()
    position = environment.reset(torch.tensor([1]))
    assert position[1].tolist() == [0, 0, 0] and environment.in_episode.tolist() == [True, True, True]
    assert position[0].tolist() == before[0].tolist() and position[2].tolist() == before[2].tolist()


def test_select_keeps_the_chosen_runs_with_their_tips_positions_and_episodes():
    weak = SimulatedTip(strength=0.3)  # breaks almost at once
    environment = LiftingEnvironment(TipBatch([STRAIGHT, weak, SimulatedTip()]))
    environment.reset()
    environment.step(actions(UP, UP, UP))
    environment.select(torch.tensor([2, 0]))
    assert environment.runs == 2 and environment.tips.tips == (SimulatedTip(), STRAIGHT)
    assert environment.position.tolist() == [[0, 0, 1], [0, 0, 1]]
    step = environment.step(actions(UP, UP))
    assert step.position.tolist() == [[0, 0, 2], [0, 0, 2]]


def play(environment, plan):
    """Step until every run's episode has ended, run i taking plan[i][t] at step t; what each run saw."""
    environment.reset()
    seen = [[] for _ in range(environment.runs)]
    t = 0
    while environment.in_episode.any():
        step = environment.step(torch.tensor([p[t] for p in plan]))
        for row in step.moved.nonzero().squeeze(1).tolist():
            seen[row].append((step.position[row].tolist(), float(step.reward[row]), bool(step.rupture[row]),
                              bool(step.success[row])))
        t += 1
    return seen


def test_a_runs_episode_does_not_depend_on_the_other_runs_of_the_batch():
    tips = [SimulatedTip(), SimulatedTip(strength=2.5), STRAIGHT, SimulatedTip(rotate_about_z(builtin_trajectory(), 90), 1.5),
            SimulatedTip(strength=6.0), SimulatedTip()]
    rng = np.random.default_rng(7)
    # Mostly up, sometimes sideways: long episodes of varied length, some to the success height.
    plan = [rng.choice(task.N_ACTIONS, size=task.SUCCESS_Z_INDEX, p=[0.8, 0.05, 0.05, 0.05, 0.05]).tolist()
            for _ in tips]
    together = play(LiftingEnvironment(TipBatch(tips)), plan)
    for run, tip in enumerate(tips):
        assert play(LiftingEnvironment(TipBatch([tip])), [plan[run]]) == [together[run]], run
    assert len({len(seen) for seen in together}) > 1  # the runs ended at different steps,
    assert {seen[-1][2:] for seen in together} == {(True, False), (False, True)}  # by ruptures and a success
