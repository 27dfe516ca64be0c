"""The registry of agent kinds and the LiftingAgent Protocol: every kind keeps the contract, and a second
kind (the tests' tally agent) is made, driven, saved and reported as the paper's Q-agent is."""

import subprocess
import sys

import pytest
import torch

from drivers.simulated.tip import SimulatedTip, TipBatch
from nanofab_cli.agent import config, kinds
from nanofab_cli.agent.interface import LiftingAgent
from tests.agent import toy_kind


@pytest.fixture(params=[*kinds.KINDS, toy_kind.TALLY.name])
def kind(request, monkeypatch):
    """Every registered kind, and the tests' second kind."""
    toy_kind.register(monkeypatch)
    return kinds.get(request.param)


def climb(agent: LiftingAgent, steps: int = 4) -> None:
    """One episode straight up from the origin that ends in a rupture, for every run."""
    runs = agent.runs
    for k in range(steps):
        last = k == steps - 1
        agent.observe(torch.tensor([[0, 0, k]]).expand(runs, 3), torch.zeros(runs, dtype=torch.long),
                      torch.full((runs,), -1.0 if last else 0.01), torch.tensor([[0, 0, k + 1]]).expand(runs, 3),
                      torch.full((runs,), last), torch.ones(runs, dtype=torch.bool))
    agent.end_episode()


# -- the contract, for every kind ----------------------------------------------------------------------


def test_every_kind_makes_agents_that_satisfy_the_protocol(kind):
    agent = kind.create(runs=3, seed=0)
    assert isinstance(agent, LiftingAgent)
    assert agent.kind == kind.name and agent.runs == 3
    assert kind.default_variant in kind.variants
    for variant in kind.variants:
        assert isinstance(kind.create(variant, runs=1), kind.agent_type())


def test_every_kind_keeps_the_leading_run_dimension(kind):
    agent = kind.create(runs=4, seed=1)
    actions = agent.act(torch.zeros(4, 3, dtype=torch.long))
    assert actions.shape == (4,) and bool(((actions >= 0) & (actions < 5)).all())
    climb(agent)
    assert agent.episodes.tolist() == [1, 1, 1, 1]
    assert isinstance(agent.train(), int)
    snapshot = agent.snapshot(2)
    assert isinstance(snapshot, list) and all(isinstance(v, float) for v in snapshot)
    part = agent.subset(torch.tensor([2]))
    assert part.runs == 1 and agent.runs == 4 and part.snapshot(0) == snapshot
    agent.select(torch.tensor([3, 2]))
    assert agent.runs == 2 and agent.snapshot(1) == snapshot


def test_every_kind_is_determined_by_its_seed_and_its_state(kind):
    where = torch.tensor([[0, 0, 3]]).expand(32, 3)
    a, b = kind.create(runs=32, seed=4), kind.create(runs=32, seed=4)
    climb(a), climb(b)
    a.train(), b.train()
    assert torch.equal(a.act(where), b.act(where))
    again = kind.from_state(a.state_dict())
    assert type(again) is type(a)
    assert [torch.equal(a.act(where), again.act(where)) for _ in range(3)] == [True] * 3
    saved = a.state_dict()
    first = a.act(where)
    climb(a)
    a.load_state_dict(saved)
    assert torch.equal(a.act(where), first)
    a.reseed(11), b.reseed(11)
    b.load_state_dict(a.state_dict())
    assert torch.equal(a.act(where), b.act(where))


def test_every_kind_can_take_a_memory_from_another_tip(kind):
    agent = kind.create(runs=1, seed=0)
    climb(agent)
    agent.mark_inherited()
    agent.reseed(3)
    climb(agent)
    assert agent.train() >= 0


def test_every_kind_names_its_arrays_and_a_figure_the_report_has():
    from nanofab_cli.report.build import FIGURE_NAMES, SNAPSHOT_FIGURES

    for kind in kinds.KINDS.values():
        arrays = kind.arrays()
        assert arrays.files and all(f.name not in ("meta.yaml", "episodes.json") for f in arrays.files)
        assert kind.figure is None or (kind.figure in SNAPSHOT_FIGURES and kind.figure in FIGURE_NAMES)


# -- the registry ----------------------------------------------------------------------------------------


def test_the_variants_are_written_once_and_read_by_simulate_and_the_report():
    from nanofab_cli.cli.simulate import AGENT_CHOICES
    from nanofab_cli.report.sources import PAPER_ORDER

    assert config.VARIANTS == ("both", "model-based", "rupture-avoidance", "baseline")
    assert kinds.VARIANTS == config.VARIANTS + ("plan",)  # Fig. 2D's four first, then the corridor planner
    assert AGENT_CHOICES == kinds.VARIANTS + ("all",)
    assert PAPER_ORDER == kinds.VARIANTS
    for variant in config.VARIANTS:
        assert kinds.of_variant(variant) is kinds.Q_NETWORK
    assert kinds.of_variant("plan") is kinds.CORRIDOR_PLANNER


def test_the_registry_and_the_variants_load_no_torch():
    code = ("import sys\n"
            "import nanofab_cli.agent, nanofab_cli.agent.kinds, nanofab_cli.agent.interface\n"
            "import nanofab_cli.cli.simulate, nanofab_cli.report.sources, nanofab_cli.report.build\n"
            "print('torch' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


def test_an_unknown_kind_or_variant_is_refused_naming_the_known_ones():
    with pytest.raises(kinds.UnknownKindError, match=r"'planner' is not a kind of agent this nanofab knows "
                                                     r"\(it knows q-network, corridor-planner\)"):
        kinds.get("planner")
    with pytest.raises(kinds.UnknownKindError, match="choose one of both, model-based, rupture-avoidance, baseline"):
        kinds.of_variant("greedy")


def test_a_variant_of_no_registered_kind_implies_the_q_agent():
    assert kinds.implied_kind("both") == kinds.implied_kind("my-own-agent") == kinds.DEFAULT_KIND == "q-network"


def test_the_default_kind_is_the_papers_q_agent():
    from nanofab_cli.agent import Agent, AgentConfig

    agent = kinds.get(kinds.DEFAULT_KIND).create(runs=1, seed=2)
    assert isinstance(agent, Agent) and agent.config == AgentConfig()


# -- a second kind plugs in: simulate, lift, the store and the report take it -----------------------------


def test_the_runner_drives_a_second_kind(monkeypatch):
    from nanofab_cli.benchmark.runner import simulate_variant

    toy_kind.register(monkeypatch)
    result = simulate_variant("tally", TipBatch.of(SimulatedTip(), 3), max_episodes=4, seed=1)
    assert [len(r.episode_lengths) for r in result.runs if r.n is None] == [4] * sum(r.n is None for r in result.runs)
    assert result.showcase.snapshots and len(result.showcase.snapshots[0]["params"]) == toy_kind.LAYERS * 5


def test_a_lift_with_a_second_kind_is_saved_in_its_kind_and_reported_with_a_note(tmp_path, monkeypatch):
    import yaml

    from drivers.factory import SimulatedStation, open_microscope
    from nanofab_cli.episode.detection import Calibration
    from nanofab_cli.episode.engine import Interrupts, LiftEngine, new_experiment
    from nanofab_cli.episode.session import starting_memory
    from nanofab_cli.report import build
    from nanofab_cli.store import TipStore

    toy_kind.register(monkeypatch)
    store = TipStore.for_tip(tmp_path, "T")
    memory = starting_memory("T", "fresh", seed=0, kind="tally")
    new_experiment(memory)
    store.save(memory)
    engine = LiftEngine(open_microscope(SimulatedStation(seed=0)), store, memory, Calibration(), None, Interrupts(),
                        max_episodes=3)
    summary = engine.run()
    assert summary.outcome in ("success", "limit") and summary.episodes >= 1
    saved = store.load()
    assert saved.agent_kind == "tally"
    meta = yaml.safe_load((store.current_generation() / "meta.yaml").read_text())
    assert meta["schema_version"] == 2 and meta["agent_kind"] == "tally"
    assert sorted(p.name for p in store.current_generation().iterdir()) == ["episodes.json", "meta.yaml", "tally.npz"]
    assert saved.episodes[0]["value_snapshot_params"]  # episode 1 is a snapshot episode
    stats, figures = build.run([], tip="T", out_dir=tmp_path / "figures", profiles_root=tmp_path)
    assert not any(p.name == build.FIGURE_NAMES["value_function"] for p in figures)
    assert stats.notes == ["T: agents of kind tally have no figure of their snapshots; none is drawn"]


def test_a_kind_is_given_only_its_own_settings_and_only_those_given():
    settings = {"bounded_target": False, "gamma": 0.5, "particles": 64, "tip_strength": 2.0}
    assert kinds.get("q-network").options_of(settings) == {"bounded_target": False, "gamma": 0.5}
    assert kinds.get("corridor-planner").options_of(settings) == {"particles": 64}
    # None is "not given": the variant keeps its own default rather than being told one
    assert kinds.get("q-network").options_of({"bounded_target": None}) == {}


@pytest.mark.parametrize("name", list(kinds.KINDS))
def test_the_settings_a_saved_agent_lacks_are_named_with_the_defaults_its_rebuilt_agent_takes(name):
    kind = kinds.get(name)
    arrays = kind.arrays()
    state = kind.create(runs=1, seed=0).state_dict()
    assert kind.defaults_taken(state) == {}
    full = arrays.config(state)
    dropped = sorted(full)[:2]
    older = dict(state, config={key: value for key, value in full.items() if key not in dropped})
    assert kind.defaults_taken(older) == {key: full[key] for key in dropped}
