"""An agent kind's settings given by name (`simulate --agent-option`): typed, checked, one line when wrong."""

import pytest

from nanofab_cli.agent import kinds
from nanofab_cli.agent.config import AgentConfig, variant_config
from nanofab_cli.agent.planner_config import PlannerConfig, config_with

PLANNER = kinds.get("corridor-planner")
Q = kinds.get("q-network")


def test_text_becomes_the_type_of_the_settings_default_and_values_pass_as_they_are():
    typed = PLANNER.parse_options("plan", {"particles": " 1024 ", "band_radius": "1.8", "edge": 2})
    assert typed == {"particles": 1024, "band_radius": 1.8, "edge": 2.0}
    assert type(typed["particles"]) is int and type(typed["edge"]) is float
    assert config_with(typed).particles == 1024  # what the agent is made with
    typed = Q.parse_options("both", {"gamma": "0.95", "batch_size": "40", "dyna_max_walk": 2})
    assert variant_config("both", options=typed) == variant_config("both", options={"gamma": 0.95, "batch_size": 40,
                                                                                   "dyna_max_walk": 2})


def test_the_names_are_every_setting_of_the_configuration_less_those_given_another_way():
    assert set(PLANNER.option_names()) == set(PlannerConfig.__dataclass_fields__)
    assert set(Q.option_names()) == set(AgentConfig.__dataclass_fields__) - {"bounded_target"}


@pytest.mark.parametrize("kind, variant, given, fragments", [
    (PLANNER, "plan", {"particlez": "3"}, ["'particlez' is not a setting of the corridor planner", "band_radius"]),
    (PLANNER, "plan", {"particles": "1.5"}, ["particles takes a whole number", "'1.5'"]),
    (PLANNER, "plan", {"particles": True}, ["particles takes a whole number"]),
    (PLANNER, "plan", {"particles": "1"}, ["particles must be a whole number from 2"]),
    (PLANNER, "plan", {"edge": "nan"}, ["edge takes a finite number"]),
    (PLANNER, "plan", {"edge": "inf"}, ["edge takes a finite number"]),
    (PLANNER, "plan", {"edge": "-1"}, ["edge must be a positive number"]),
    (PLANNER, "plan", {"memory": "1.5"}, ["memory must lie in (0, 1]"]),
    (PLANNER, "plan", {"window": "9" * 30}, ["window takes a whole number"]),
    (PLANNER, "plan", {"edge": "0x10"}, ["edge takes a finite number"]),
    (Q, "both", {"particles": "3"}, ["'particles' is not a setting of the q-network agents", "gamma"]),
    (Q, "both", {"bounded_target": "false"}, ["bounded_target: give it as --bounded-target or --paper-target"]),
    (Q, "baseline", {"model_fraction": "0.5"}, ["baseline variant has no environment model"]),
    (Q, "rupture-avoidance", {"model_fraction": "0.5"}, ["rupture-avoidance variant has no environment model"]),
    (Q, "model-based", {"T_train": "-0.2"}, ["model-based variant has no rupture avoidance"]),
    (Q, "both", {"gamma": "1"}, ["gamma must lie in [0, 1), found 1.0"]),
    (Q, "both", {"T_act": "0"}, ["T_act must be positive"]),
    (Q, "both", {"learning_rate": "-1e-3"}, ["learning_rate must lie in (0, 1]"]),
    (Q, "both", {"batch_size": "0"}, ["batch_size must lie in [1, 10000]"]),
    (Q, "both", {"batch_size": "1"}, ["leaves no sample of replay"]),
    (Q, "both", {"target_update_period": "0"}, ["target_update_period must lie in [1, 1000000]"]),
    (Q, "both", {"dyna_max_walk": "-1"}, ["dyna_max_walk must lie in [0, 1000]"]),
    (Q, "both", {"priority_exponent": "11"}, ["priority_exponent must lie in [0, 10]"]),
    (Q, "both", {"max_train_steps": "2.5"}, ["max_train_steps takes a whole number"]),
])
def test_a_bad_setting_is_one_line_naming_it(kind, variant, given, fragments):
    with pytest.raises(ValueError) as caught:
        kind.parse_options(variant, given)
    message = str(caught.value)
    assert "\n" not in message and len(message) < 600
    for fragment in fragments:
        assert fragment in message


def test_the_variant_that_fixes_a_setting_refuses_it_and_the_ones_that_take_it_use_it():
    for variant in ("both", "model-based"):
        typed = Q.parse_options(variant, {"model_fraction": "0.5"})
        assert variant_config(variant, options=typed).model_fraction == 0.5
    for variant in ("both", "rupture-avoidance"):
        typed = Q.parse_options(variant, {"T_train": "-0.2"})
        assert variant_config(variant, options=typed).T_train == -0.2


@pytest.mark.parametrize("text, value", [("true", True), ("Yes", True), ("on", True), ("1", True),
                                         ("false", False), ("NO", False), ("off", False), ("0", False)])
def test_a_true_or_false_setting_takes_the_usual_words(text, value):
    from nanofab_cli.agent.options import _typed

    assert _typed("flag", text, bool) is value


def test_a_true_or_false_setting_refuses_anything_else():
    from nanofab_cli.agent.options import _typed

    for text in ("maybe", "2", 1, None):
        with pytest.raises(ValueError, match="flag takes true or false"):
            _typed("flag", text, bool)


def test_a_kind_without_options_refuses_any(monkeypatch):
    from tests.agent import toy_kind

    tally = toy_kind.register(monkeypatch)
    assert tally.option_names() == () and tally.parse_options("tally", {}) == {}
    with pytest.raises(ValueError, match="agents of kind tally take no agent options"):
        tally.parse_options("tally", {"gamma": "0.5"})


def test_more_settings_than_a_configuration_has_are_refused_before_they_are_read():
    from nanofab_cli.agent.options import MAX_OPTIONS

    with pytest.raises(ValueError, match="agent options: the corridor planner has"):
        PLANNER.parse_options("plan", {f"x{i}": "1" for i in range(MAX_OPTIONS + 1)})
