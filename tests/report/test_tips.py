"""Reports of real tips: the tip adapter and `nanofab report --tip/--tips`."""

import json

from nanofab_cli.report.tips import tip_group
from tests.cli.helpers import nanofab, one_error_line


def experiment(number, state, n=None, confirmation=None):
    return {"number": number, "state": state, "n": n, "confirmation": confirmation}


def episodes_of(number, outcomes):
    out = []
    for k, outcome in enumerate(outcomes, start=1):
        z = 14.0 if outcome == "success" else 2.0 + k * 0.1
        out.append({"experiment": number, "episode": k, "outcome": outcome, "steps": int(z * 10),
                    "final_position": [-0.3 * k, 0.3, z],
                    "trajectory": [[0.0, 0.0, 0.1 * i] for i in range(int(z * 10))] + [[-0.3 * k, 0.3, z]]})
    return out


def test_changed_tips_are_excluded_and_rejected_successes_are_not_successes():
    experiments = [
        experiment(1, "success", 3, {"vacancy": True, "tip_changed": False}),
        experiment(2, "success", 2, {"vacancy": False, "tip_changed": False}),
        experiment(3, "success", 4, {"vacancy": True, "tip_changed": True}),
        experiment(4, "success", 1),
        experiment(5, "limit"),
        experiment(6, "running"),
    ]
    episodes = (episodes_of(1, ["rupture", "rupture", "success"]) + episodes_of(2, ["rupture", "success"])
                + episodes_of(3, ["rupture"] * 3 + ["success"]) + episodes_of(4, ["success"])
                + episodes_of(5, ["rupture"] * 2) + episodes_of(6, ["rupture"]))
    group, states = tip_group("D", experiments, episodes)
    assert [x.name for x in group.experiments] == ["D/1", "D/2", "D/4", "D/5"]
    assert [x.n for x in group.experiments] == [3, None, 1, None]
    assert states == {"confirmed": 1, "rejected": 1, "excluded": 1, "unconfirmed": 1, "agent failure": 1, "running": 1}
    assert [e.outcome for e in group.experiments[0].episodes] == ["rupture", "rupture", "success"]


def test_report_of_a_tip_after_a_lift_draws_its_figures(tmp_path):
    assert nanofab("lift", "--tip", "D", "--agent", "fresh", "--profiles", str(tmp_path), "--seed", "0",
                   "--tip-strength", "2.5").returncode == 0
    assert nanofab("deposit-check", "--tip", "D", "--profiles", str(tmp_path), "--vacancy").returncode == 0
    figs = tmp_path / "figs"
    result = nanofab("report", "--tip", "D", "--profiles", str(tmp_path), "--out", str(figs))
    assert result.returncode == 0, result.stderr
    assert "confirmed" in result.stdout
    assert (figs / "fig2d_episodes.png").stat().st_size > 10_000
    assert (figs / "rupture_probability.png").exists()
    assert (figs / "value_function.png").exists()  # from the weights lift kept after chosen episodes
    data = json.loads(nanofab("report", "--tip", "D", "--profiles", str(tmp_path), "--format", "json").stdout)
    assert data["group_label"] == "tip"
    assert data["groups"][0]["successes"] == 1
    assert data["settings"]["confirmation_states"]["D"] == {"confirmed": 1}


def test_report_of_an_unknown_tip_is_one_line(tmp_path):
    one_error_line(nanofab("report", "--tips", "X", "Y", "--profiles", str(tmp_path)), "no such tip 'X'")


def test_an_unreadable_episode_record_is_a_report_error(tmp_path):
    from nanofab_cli.agent import Agent, AgentConfig
    from nanofab_cli.report.groups import ReportError
    from nanofab_cli.report.tips import from_tips
    from nanofab_cli.store import TipMemory, TipStore

    memory = TipMemory(tip="D", agent_state=Agent(AgentConfig(), 1).state_dict())
    memory.experiments.append(experiment(1, "limit"))
    memory.episodes.append({"experiment": 1, "episode": 1, "outcome": "rupture", "steps": 3})
    TipStore.for_tip(tmp_path, "D").save(memory)
    import pytest

    with pytest.raises(ReportError, match="tip D: an episode record"):
        from_tips(["D"], tmp_path)


def test_a_tips_agent_figure_is_drawn_on_the_plane_of_all_its_experiments_paths():
    """The snapshot of episode 1 is of a short path astray; the experiment's success went its own way, which a
    turned molecule's does: the plane is the one of all the experiment's kept paths."""
    import math

    import pytest

    from nanofab_cli.profile_schema import SNAPSHOT_FIELD
    from nanofab_cli.report.tips import tip_showcase

    def along(degrees, steps):
        c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
        return [[0.03 * i * c, 0.03 * i * s, 0.1 * i] for i in range(steps + 1)]

    records = episodes_of(1, ["rupture", "success"])
    records[0].update(trajectory=along(150.0, 20), **{SNAPSHOT_FIELD: [0.5] * 8})
    records[1]["trajectory"] = along(60.0, 140)
    showcase = tip_showcase("D", [experiment(1, "success", 2, {"vacancy": True, "tip_changed": False})], records)
    assert [s.episode for s in showcase.snapshots] == [1]
    assert showcase.direction_xy == pytest.approx((0.5, 3**0.5 / 2), abs=0.03)
