"""The lattice as the agent computes with it: the task's lattice and actions as tensors, and run-tagged keys."""

import numpy as np
import torch

from drivers import task
from nanofab_cli.agent import lattice


def test_the_action_tensor_is_the_tasks_actions():
    assert lattice.ACTION_STEPS.dtype == torch.long
    assert lattice.ACTION_STEPS.tolist() == [list(step) for step in task.ACTION_STEPS]
    assert lattice.ACTION_NAMES == task.ACTION_NAMES and lattice.N_ACTIONS == task.N_ACTIONS


def test_positions_in_angstrom_are_the_tasks_to_the_last_bit():
    index = torch.randint(-300, 300, (1000, 3), generator=torch.Generator().manual_seed(0))
    mine = lattice.to_angstrom(index)
    assert mine.dtype == torch.float32
    assert np.array_equal(mine.numpy(), task.to_angstrom(index.numpy()))


def test_a_key_tagged_with_its_run_splits_back_into_run_and_position():
    index = torch.tensor([[3, -4, 140], [-32767, 32767, 0]])
    row = torch.tensor([5, 2**15 - 1])
    back_row, back_index = lattice.split_key(lattice.key(index, row))
    assert back_row.tolist() == row.tolist() and torch.equal(back_index, index)
    step = lattice.ACTION_STEPS[1]
    assert torch.equal(lattice.key(index[:1] + step), lattice.key(index[:1]) + lattice.key_step(step))
