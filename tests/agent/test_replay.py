import torch

from nanofab_cli.agent import lattice
from nanofab_cli.agent.replay import KEY_FLAGS, Experience, KeySet, contains


def add(experience, s, a, r, s2, terminal):
    runs = experience.runs
    experience.add(
        torch.tensor([s] * runs), torch.tensor([a] * runs), torch.tensor([r] * runs),
        torch.tensor([s2] * runs), torch.tensor([terminal] * runs), torch.ones(runs, dtype=torch.bool),
    )


def filled(runs=2, n=10):
    experience = Experience(runs, capacity=4)  # small, so that adding grows it
    for i in range(n):
        add(experience, [0, 0, i], 0, 0.01, [0, 0, i + 1], False)
    return experience


def test_adding_keeps_every_transition_and_grows():
    experience = filled(n=10)
    assert experience.size.tolist() == [10, 10]
    assert experience.data.shape[1] >= 10
    assert experience.data[0, 9, 2].item() == 9


def test_a_new_transition_gets_the_highest_priority():
    experience = filled(runs=1, n=5)
    index = torch.arange(5).unsqueeze(0)
    experience.update_priorities(index, torch.tensor([[0.1, 2.0, 0.1, 0.1, 0.1]]), exponent=1.0, epsilon=0.0)
    add(experience, [0, 0, 5], 0, 0.01, [0, 0, 6], False)
    assert experience.priority[0, 5].item() == experience.priority[0, :5].max().item() == 2.0


def test_prioritized_sampling_favours_large_td_errors():
    experience = filled(runs=1, n=10)
    td = torch.full((1, 10), 0.01)
    td[0, 3] = 1.0
    experience.update_priorities(torch.arange(10).unsqueeze(0), td, exponent=1.0, epsilon=0.0)
    index, _ = experience.sample(20000, torch.Generator().manual_seed(0))
    share = (index == 3).float().mean().item()
    assert abs(share - 1.0 / 1.09) < 0.02  # priority 1 against nine of 0.01


def test_samples_never_reach_past_a_runs_own_transitions():
    experience = Experience(2, capacity=4)
    mask = torch.tensor([True, False])
    for i in range(6):
        experience.add(torch.tensor([[0, 0, i]] * 2), torch.zeros(2, dtype=torch.long), torch.zeros(2),
                       torch.tensor([[0, 0, i + 1]] * 2), torch.zeros(2, dtype=torch.bool), mask)
    experience.add(torch.tensor([[0, 0, 0]] * 2), torch.zeros(2, dtype=torch.long), torch.zeros(2),
                   torch.tensor([[0, 0, 1]] * 2), torch.zeros(2, dtype=torch.bool), ~mask)
    index, rows = experience.sample(500, torch.Generator().manual_seed(0))
    assert index[1].max().item() == 0
    assert index[0].max().item() <= 5


def test_known_positions_separate_ruptures_successes_and_visited_states():
    experience = Experience(2)
    runs = torch.ones(2, dtype=torch.bool)
    step = lambda s, s2, r, t, m=runs: experience.add(  # noqa: E731
        torch.tensor(s), torch.zeros(2, dtype=torch.long), torch.tensor(r), torch.tensor(s2), torch.tensor(t), m)
    step([[0, 0, 0], [0, 0, 0]], [[1, 0, 1], [0, 0, 1]], [0.01, 0.01], [False, False])
    step([[1, 0, 1], [0, 0, 1]], [[1, 0, 2], [0, 0, 2]], [-1.0, 1.0], [True, True])
    known = experience.known_positions()
    assert known.visited_count.tolist() == [2, 2]
    both_runs = torch.arange(2)
    rupture_keys = lattice.key(torch.tensor([[1, 0, 2], [1, 0, 2]]), both_runs)
    assert known.ruptures.contains(rupture_keys).tolist() == [True, False]
    success_keys = lattice.key(torch.tensor([[0, 0, 2], [0, 0, 2]]), both_runs)
    assert known.successes.contains(success_keys).tolist() == [False, True]


def test_state_dict_round_trip_is_exact():
    experience = filled(n=7)
    again = Experience.from_state_dict(experience.state_dict())
    assert torch.equal(again.size, experience.size)
    assert torch.equal(again.data[:, :7], experience.data[:, :7])
    assert torch.equal(again.priority[:, :7], experience.priority[:, :7])


def test_tagged_membership_matches_the_per_run_rows():
    experience = Experience(runs=2)
    keys = torch.tensor([[3, 9, 12], [5, 9, 40]])
    rows = torch.arange(2).unsqueeze(1).expand(-1, 3)
    tagged = torch.sort(lattice.with_row(keys, rows).flatten()).values
    query = torch.tensor([[9, 5, 12, 40], [9, 5, 12, 40]])
    expected = [[True, False, True, False], [True, True, False, True]]
    assert contains(tagged, lattice.with_row(query, torch.arange(2).unsqueeze(1))).tolist() == expected
    assert not contains(torch.empty(0, dtype=torch.long), query).any()
    assert len(experience.known_positions().ruptures) == 0


def test_ruptures_inherited_from_another_tip_are_not_known_to_the_model():
    experience = Experience(1)
    one = torch.ones(1, dtype=torch.bool)
    step = lambda s, s2, r, t: experience.add(  # noqa: E731
        torch.tensor([s]), torch.zeros(1, dtype=torch.long), torch.tensor([r]), torch.tensor([s2]), torch.tensor([t]), one)
    step([0, 0, 0], [0, 0, 1], 0.01, False)
    step([0, 0, 1], [0, 0, 2], -1.0, True)  # the pretrained tip's rupture
    experience.mark_inherited()
    step([0, 0, 0], [1, 0, 1], 0.01, False)
    step([1, 0, 1], [1, 0, 2], -1.0, True)  # this tip's rupture
    known = experience.known_positions()
    run0 = torch.zeros(1)
    theirs, ours = lattice.key(torch.tensor([[0, 0, 2]]), run0), lattice.key(torch.tensor([[1, 0, 2]]), run0)
    assert not known.ruptures.contains(theirs).any() and known.ruptures.contains(ours).all()
    assert known.visited_count.tolist() == [3]  # (0,0,0), (0,0,1), (1,0,1): inherited states still start samples
    again = Experience.from_state_dict(experience.state_dict())
    assert again.inherited.tolist() == [2]
    older = {k: v for k, v in experience.state_dict().items() if k != "inherited"}
    assert Experience.from_state_dict(older).inherited.tolist() == [0]


def test_key_set_answers_exactly_as_the_sorted_search_even_when_residues_collide():
    g = torch.Generator().manual_seed(4)
    keys = torch.unique(lattice.key(torch.randint(-40, 40, (500, 3), generator=g), torch.randint(0, 8, (500,), generator=g)))
    # Queries: every key, keys moved by multiples of the prime (same flag, not in the set), random keys.
    colliding = keys + KEY_FLAGS * torch.randint(1, 5, keys.shape, generator=g)
    random = lattice.key(torch.randint(-40, 40, (5000, 3), generator=g), torch.randint(0, 8, (5000,), generator=g))
    query = torch.cat([keys, colliding, random]).view(-1, 1)
    answer = KeySet(keys).contains(query)
    assert torch.equal(answer, contains(keys, query))
    assert answer.view(-1)[: len(keys)].all() and not answer.view(-1)[len(keys) : 2 * len(keys)].any()
    assert not KeySet(torch.empty(0, dtype=torch.long)).contains(query).any()
