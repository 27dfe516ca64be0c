"""The lifting task: the lattice, the five actions, the rewards, the success height and how a step ends."""

import subprocess
import sys

import numpy as np
import pytest

from drivers import task
from drivers.task import StepOutcome


def test_the_lattice_is_0_3_angstrom_laterally_and_0_1_in_z():
    assert task.STEP_ANGSTROM == (0.3, 0.3, 0.1)
    assert task.to_angstrom(np.array([1, -2, 3])) == pytest.approx([0.3, -0.6, 0.3])


def test_every_action_climbs_one_z_step_with_at_most_one_lateral_step():
    steps = np.array(task.ACTION_STEPS)
    assert len(task.ACTION_NAMES) == len(steps) == task.N_ACTIONS == 5
    assert (steps[:, 2] == 1).all()
    assert (np.abs(steps[:, :2]).sum(axis=1) <= 1).all()
    assert len({tuple(s) for s in steps}) == 5
    named = dict(zip(task.ACTION_NAMES, task.ACTION_STEPS))
    assert named == {"up": (0, 0, 1), "up+x": (1, 0, 1), "up-x": (-1, 0, 1), "up+y": (0, 1, 1), "up-y": (0, -1, 1)}


def test_lattice_indices_go_to_angstrom_and_back():
    index = np.random.default_rng(0).integers(-300, 300, size=(1000, 3))
    assert np.array_equal(task.to_index(task.to_angstrom(index)), index)
    assert task.to_angstrom(index).dtype == np.float32  # as the agent's network sees them
    assert np.array_equal(task.to_index(np.array([0.31, -0.14, 1.449])), [1, 0, 14])


def test_the_rewards_are_the_papers():
    assert (task.STEP_REWARD, task.SUCCESS_REWARD, task.RUPTURE_REWARD) == (0.01, 1.0, -1.0)
    assert dict(task.REWARD) == {StepOutcome.CONTINUE: 0.01, StepOutcome.RUPTURE: -1.0, StepOutcome.SUCCESS: 1.0}
    with pytest.raises(TypeError):
        task.REWARD[StepOutcome.SUCCESS] = 2.0  # written once, changed nowhere


def test_a_broken_bond_is_a_rupture_at_any_height_and_an_intact_one_at_14_angstrom_a_success():
    holds = np.array([False, False, True, True, True, True])
    z_index = np.array([3, 150, 3, 139, 140, 141])
    steps = task.classify_steps(holds, z_index)
    assert steps.rupture.tolist() == [True, True, False, False, False, False]
    assert steps.success.tolist() == [False, False, False, False, True, True]
    assert steps.reward.tolist() == [-1.0, -1.0, 0.01, 0.01, 1.0, 1.0]


def test_the_step_outcome_in_angstrom_agrees_with_the_lattice_classification():
    for holds in (False, True):
        for k in range(130, 150):
            z = float(task.to_angstrom(np.array([0, 0, k]))[2])
            lattice = task.classify_steps(np.array([holds]), np.array([k]))
            expected = (StepOutcome.RUPTURE if lattice.rupture[0] else
                        StepOutcome.SUCCESS if lattice.success[0] else StepOutcome.CONTINUE)
            assert task.step_outcome(holds, z) is expected, (holds, k)
            assert task.REWARD[expected] == lattice.reward[0]


def test_the_success_height_is_the_z_index_and_the_calibrations_default():
    from nanofab_cli.episode.detection import Calibration

    assert task.SUCCESS_HEIGHT_ANGSTROM == 14.0
    assert task.SUCCESS_Z_INDEX * task.Z_STEP_ANGSTROM == pytest.approx(task.SUCCESS_HEIGHT_ANGSTROM)
    assert task.to_angstrom(np.array([0, 0, task.SUCCESS_Z_INDEX]))[2] >= task.SUCCESS_HEIGHT_ANGSTROM
    assert task.to_angstrom(np.array([0, 0, task.SUCCESS_Z_INDEX - 1]))[2] < task.SUCCESS_HEIGHT_ANGSTROM
    assert Calibration().success_height_angstrom == task.SUCCESS_HEIGHT_ANGSTROM


def test_the_task_needs_no_torch():
    code = "import sys, drivers.task, drivers.simulated.tip; print('torch' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"
