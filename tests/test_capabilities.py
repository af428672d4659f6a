"""Capabilities declared once on each class (failsafe_nav/capabilities.py) and read wherever a
command asks what a policy can do."""

import pytest

from failsafe_nav.arguments import ConfigError, import_class
from failsafe_nav.capabilities import Capabilities, capabilities_of, is_planner
from failsafe_nav.config import load_config
from failsafe_nav.config.compose import compose_option, group_options

EXPECTED = {  # option: (trains, privileged, on_policy, imitation_scores)
    "dqn": (True, False, False, "action_value"),
    "drqn": (True, False, False, "action_value"),
    "ppo": (True, False, True, "logits"),
    "coastal_planner": (False, True, False, None),
    "shortest_planner": (False, True, False, None),
    "belief_planner": (False, True, False, None),
    "seen_map_planner": (False, False, False, None),
}


def test_every_shipped_agent_option_declares_what_it_can_do():
    assert set(group_options("agent")) == set(EXPECTED)
    for name, (trains, privileged, on_policy, scores) in EXPECTED.items():
        cls = import_class(compose_option("agent", name, "agent")._target_, "agent")
        declared = capabilities_of(cls)
        assert (declared.trains, declared.privileged, declared.on_policy, declared.imitation_scores) == (
            trains,
            privileged,
            on_policy,
            scores,
        ), name
        assert is_planner(cls) == (not trains)


def test_a_class_that_declares_nothing_can_do_nothing_and_a_bad_declaration_is_refused():
    class Plain:
        pass

    assert capabilities_of(Plain) == Capabilities() and not is_planner(Plain)
    with pytest.raises(ValueError, match="imitation_scores='q': expected one of action_value, logits"):
        Capabilities(imitation_scores="q")


def test_the_checks_read_the_declarations():
    # a reference must need no training, a teacher's policy must be privileged
    with pytest.raises(ConfigError, match="agent=dqn is a learning agent, not a reference"):
        load_config(["eval.references=[dqn]"])
    with pytest.raises(ConfigError, match="is not a privileged policy"):
        # the seen-map planner plans on the robot's own map: a planner, but not privileged
        target = "teacher.policy._target_=failsafe_nav.agents.seen_map_planner.SeenMapPlanner"
        load_config(["teacher=coastal_planner", target])
