"""A component's constructor is the one source of its config: schemas generated from signatures,
checks carried as ``Annotated`` metadata, agents' config dataclasses beside their classes."""

import dataclasses
import sys
import textwrap
from typing import Annotated, Any, Optional

import pytest
from omegaconf import OmegaConf

from failsafe_nav import load_config
from failsafe_nav.arguments import (
    ConfigError,
    at_least,
    checked,
    config_type,
    non_negative,
    one_of,
    positive,
    schema_of,
)


class Sprinkler:
    """A made-up component with every kind of argument the generator meets."""

    @checked
    def __init__(
        self,
        rate: Annotated[float, positive()] = 2.5,
        count: Annotated[int, at_least(1)] = 3,
        mode: Annotated[str, one_of("mist", "jet")] = "mist",
        widths: tuple[float, ...] = (0.5, 1.0),
        labels: dict[str, float] | None = None,
        device: Any = None,
        path: str = "",
    ):
        self.rate, self.count, self.mode, self.widths = rate, count, mode, widths


class BigSprinkler(Sprinkler):
    @checked
    def __init__(self, reach: Annotated[float, non_negative()] = 4.0, **kwargs):
        super().__init__(**kwargs)
        self.reach = reach


def test_the_schema_is_the_signature_with_its_types_defaults_and_target():
    schema = schema_of(Sprinkler)
    fields = {f.name: f for f in dataclasses.fields(schema)}
    assert list(fields) == ["_target_", "rate", "count", "mode", "widths", "labels", "device", "path"]
    node = OmegaConf.structured(schema)
    assert node._target_ == "tests.test_arguments.Sprinkler"
    assert OmegaConf.to_container(node) == {
        "_target_": "tests.test_arguments.Sprinkler",
        "rate": 2.5,
        "count": 3,
        "mode": "mist",
        "widths": [0.5, 1.0],  # a tuple default becomes the list a config holds
        "labels": None,
        "device": None,
        "path": "",
    }
    node.rate = "4"  # typed: a string that is a float is converted, one that is not is refused
    assert node.rate == 4.0
    with pytest.raises(Exception, match="could not be converted to Float"):
        node.rate = "abc"


def test_a_subclass_schema_follows_kwargs_up_to_its_parent():
    names = [f.name for f in dataclasses.fields(schema_of(BigSprinkler))]
    assert names == ["_target_", "reach", "rate", "count", "mode", "widths", "labels", "device", "path"]


def test_config_types_keep_what_omegaconf_can_type_and_the_checks():
    assert config_type(float) is float
    assert config_type(tuple[float, ...]) == list[float]
    assert config_type(dict[str, float] | None) == Optional[dict[str, float]]  # noqa: UP045
    assert config_type(Annotated[int, at_least(2)]).__metadata__[0].allowed == "an integer >= 2"
    assert config_type(type) is Any and config_type(tuple[int, str]) is Any


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"rate": 0.0}, "rate=0.0 is not allowed: expected a number > 0"),
        ({"count": 0}, "count=0 is not allowed: expected an integer >= 1"),
        ({"mode": "fog"}, "mode='fog' is not allowed: expected one of mist, jet"),
        ({"reach": -1.0}, "reach=-1.0 is not allowed: expected a number >= 0"),
    ],
)
def test_building_from_python_runs_the_same_checks(kwargs, message):
    with pytest.raises(ConfigError, match=f"^{message}$".replace("(", r"\(").replace(")", r"\)")):
        BigSprinkler(**kwargs)
    assert BigSprinkler(rate=1.0, reach=0.0).rate == 1.0


def test_every_shipped_option_is_typed_by_its_classs_generated_schema():
    cfg = load_config(["localiser=ekf_slam", "map=strait", "reward=belief"])
    assert OmegaConf.get_type(cfg.localiser).__name__ == "EKFSLAMLocaliserConfig"
    assert cfg.localiser.jacobians == "observability_constrained" and cfg.localiser.dt == 0.25
    assert cfg.map.sensor_range == cfg.env.sensor_range == 5.0  # the YAML's interpolation
    assert cfg.reward.max_position_std == 0.3 and cfg.reward.goal_tolerance == 0.5  # BeliefReward's own and its base's
    cfg = load_config(["agent=ppo"])
    assert OmegaConf.get_type(cfg.agent).__name__ == "PPOConfig"


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["localiser=ekf_slam", "localiser.jacobians=exact"], "localiser.jacobians='exact' is not allowed"),
        (["seed=-1"], r"seed=-1 is not allowed: expected an integer >= 0"),
        (["eval.seed=-3"], r"eval.seed=-3 is not allowed: expected an integer >= 0"),
        (["+train.foo=1"], r"train.foo is not a key of train \(it has total_frames, "),
        (["+env.world.drift=1"], r"env.world.drift is not a key of env.world \(it has integration, "),
        (["agent=ppo", "+agent.loudness=2"], r"agent.loudness is not an argument of failsafe_nav.agents.PPOAgent"),
    ],
)
def test_bad_values_and_unknown_keys_fail_in_one_line_naming_the_key(overrides, message):
    with pytest.raises(ConfigError, match=message) as err:
        load_config(overrides)
    assert "\n" not in str(err.value)


def test_group_additions_stay_allowed():
    cfg = load_config(["+experiment=route_study", "+localiser@eval.under.dead_reckoning=dead_reckoning"])
    assert cfg.eval.episodes == 200 and "dead_reckoning" in cfg.eval.under


USER_PACKAGE = {
    "loud_nav/__init__.py": """
        from dataclasses import dataclass
        from typing import Annotated

        from failsafe_nav.agents.dqn import DQNAgent, DQNConfig
        from failsafe_nav.arguments import checked, positive
        from failsafe_nav.transforms import FailsafeReward


        @dataclass
        class LoudDQNConfig(DQNConfig):
            _target_: str = "loud_nav.LoudDQN"
            name: str = "louddqn"
            loudness: Annotated[float, positive()] = 1.0


        class LoudDQN(DQNAgent):
            config_class = LoudDQNConfig


        class TallReward(FailsafeReward):
            @checked
            def __init__(self, height: Annotated[float, positive()] = 2.0, **kwargs):
                super().__init__(**kwargs)
                self.height = height
    """,
    "loud_nav/conf/agent/louddqn.yaml": """
        defaults:
          - dqn
          - _self_
        _target_: loud_nav.LoudDQN
        name: louddqn
        loudness: 3.0
    """,
    "loud_nav/conf/reward/tall.yaml": """
        defaults:
          - failsafe
          - _self_
        _target_: loud_nav.TallReward
        height: 5.0
    """,
}


@pytest.fixture
def loud_nav(tmp_path, monkeypatch):
    for name, text in USER_PACKAGE.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip())
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path / "loud_nav" / "conf"
    sys.modules.pop("loud_nav", None)


def test_a_users_agent_inherits_a_shipped_one_and_adds_a_checked_argument(loud_nav):
    cfg = load_config(["agent=louddqn", "reward=tall"], config_dirs=[loud_nav])
    assert cfg.agent.loudness == 3.0 and cfg.agent.n_steps == 3  # its own argument and DQN's
    assert cfg.reward.height == 5.0 and cfg.reward.r_goal == 600.0
    with pytest.raises(ConfigError, match=r"^agent.loudness: Value 'abc' of type 'str' could not be converted"):
        load_config(["agent=louddqn", "agent.loudness=abc"], config_dirs=[loud_nav])
    with pytest.raises(ConfigError, match=r"^agent.loudness=-1.0 is not allowed: expected a number > 0$"):
        load_config(["agent=louddqn", "agent.loudness=-1"], config_dirs=[loud_nav])
    with pytest.raises(ConfigError, match=r"^reward.height=0.0 is not allowed: expected a number > 0$"):
        load_config(["reward=tall", "reward.height=0"], config_dirs=[loud_nav])
    with pytest.raises(ConfigError, match=r"^agent.loudnes is not an argument of loud_nav.LoudDQN"):
        load_config(["agent=louddqn", "+agent.loudnes=2"], config_dirs=[loud_nav])
