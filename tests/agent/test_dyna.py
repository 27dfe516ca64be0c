import torch

from nanofab_cli.agent import lattice
from nanofab_cli.agent.dyna import model_samples
from nanofab_cli.agent.replay import Experience, contains


def straight_up_experience(rupture_at: int, runs: int = 1) -> Experience:
    """Episodes straight up from the origin that rupture at z index `rupture_at`, plus a rupture beside the path."""
    experience = Experience(runs)
    all_runs = torch.ones(runs, dtype=torch.bool)
    for k in range(rupture_at):
        terminal = k + 1 == rupture_at
        experience.add(
            torch.tensor([[0, 0, k]] * runs), torch.zeros(runs, dtype=torch.long),
            torch.full((runs,), -1.0 if terminal else 0.01), torch.tensor([[0, 0, k + 1]] * runs),
            torch.full((runs,), terminal), all_runs,
        )
    # a second episode that ruptured one step to the side of the path
    experience.add(torch.tensor([[0, 0, 0]] * runs), torch.ones(runs, dtype=torch.long), torch.full((runs,), -1.0),
                   torch.tensor([[1, 0, 1]] * runs), torch.ones(runs, dtype=torch.bool), all_runs)
    return experience


def test_model_samples_never_start_or_walk_onto_a_known_rupture():
    known = straight_up_experience(5, runs=3).known_positions()
    s, a, r, s2, terminal = model_samples(known, 20000, 4, torch.Generator().manual_seed(0))
    runs = torch.arange(3).unsqueeze(1)
    assert not contains(known.ruptures.keys, lattice.key(s, runs)).any()


def test_model_scores_known_ruptures_minus_one_and_terminal():
    known = straight_up_experience(5).known_positions()
    s, a, r, s2, terminal = model_samples(known, 20000, 4, torch.Generator().manual_seed(1))
    at_rupture = contains(known.ruptures.keys, lattice.key(s2, torch.zeros(1, 1)))
    assert at_rupture.any()
    assert (r[at_rupture] == -1.0).all() and terminal[at_rupture].all()
    assert (r[~at_rupture] == 0.01).all() and not terminal[~at_rupture].any()
    # the successor really is the start moved by the action
    assert torch.equal(s2, s + lattice.ACTION_STEPS[a])


def test_model_walk_moves_up_to_four_lattice_steps_with_z_up_or_down():
    known = straight_up_experience(30).known_positions()
    s, *_ = model_samples(known, 20000, 4, torch.Generator().manual_seed(2))
    lateral = s[..., :2].abs().sum(-1)
    assert lateral.max().item() == 4
    assert s[..., 2].min().item() < 0  # walks go down in z too
    assert s[..., 2].max().item() <= 29 + 4


def test_model_rewards_known_success_plus_one():
    experience = Experience(1)
    experience.add(torch.tensor([[0, 0, 0]]), torch.zeros(1, dtype=torch.long), torch.tensor([1.0]),
                   torch.tensor([[0, 0, 1]]), torch.tensor([True]), torch.tensor([True]))
    s, a, r, s2, terminal = model_samples(experience.known_positions(), 5000, 0, torch.Generator().manual_seed(3))
    hit = (a == 0)
    assert (r[hit] == 1.0).all() and terminal[hit].all()
