"""Constructor defaults and config-schema defaults cannot drift apart."""

import dataclasses
import inspect

import pytest
from hydra.utils import get_class

from failsafe_nav.config.schema import SCHEMAS


def constructor_defaults(cls) -> dict:
    """Keyword defaults of ``cls.__init__`` and of the parents it forwards ``**kwargs`` to."""
    defaults = {}
    for klass in reversed(cls.__mro__):
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        for name, parameter in inspect.signature(init).parameters.items():
            if parameter.default is not inspect.Parameter.empty:
                defaults[name] = parameter.default
    return defaults


def schema_defaults(schema) -> dict:
    out = {}
    for f in dataclasses.fields(schema):
        value = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        )
        if f.name == "_target_" or value is dataclasses.MISSING or (isinstance(value, str) and value.startswith("${")):
            continue  # interpolations take the env's value: checked by the env tests
        out[f.name] = value
    return out


TARGETED = [
    (group, name, schema)
    for group, options in SCHEMAS.items()
    for name, schema in options.items()
    if any(f.name == "_target_" for f in dataclasses.fields(schema))
]


@pytest.mark.parametrize("group, name, schema", TARGETED, ids=[f"{g}/{n}" for g, n, _ in TARGETED])
def test_every_constructor_default_matches_its_schema(group, name, schema):
    cls = get_class(schema._target_)
    given = constructor_defaults(cls)
    for field_name, value in schema_defaults(schema).items():
        if field_name in given:
            default = given[field_name]
            if isinstance(default, tuple) and isinstance(value, list):  # an immutable default, the schema's list
                default = list(default)
            same = default == value or (given[field_name] is None and value in ({}, []))  # None: "the default ones"
            assert same, (
                f"{group}/{name}: {cls.__name__}({field_name}={given[field_name]!r}) but the schema says {value!r}"
            )


def test_the_simulator_and_the_endpoint_rules_default_to_the_env_schema():
    from failsafe_nav.config.schema import EnvConfig, MotionNoiseConfig, RewardConfig, SensorNoiseConfig
    from failsafe_nav.sim.env import LandmarkNavEnv
    from failsafe_nav.sim.start_goal import EndpointRules

    env, motion, sensor = EnvConfig(), MotionNoiseConfig(), SensorNoiseConfig()
    rules = EndpointRules()
    assert (
        rules.sensor_range,
        rules.min_visible,
        rules.visibility_margin,
        rules.clearance,
        rules.min_distance,
        rules.max_distance,
    ) == (
        env.sensor_range,
        RewardConfig().min_landmarks,
        env.endpoint_visibility_margin,
        env.start_clearance,
        env.min_goal_distance,
        env.max_goal_distance,
    )
    given = constructor_defaults(LandmarkNavEnv)
    expected = {
        "num_envs": env.num_envs,
        "dt": env.dt,
        "sensor_range": env.sensor_range,
        "landmark_radius": env.landmark_radius,
        "robot_radius": env.robot_radius,
        "v_std": motion.v_std,
        "w_std": motion.w_std,
        "range_std": sensor.range_std,
        "bearing_std": sensor.bearing_std,
        "linear_velocities": tuple(env.linear_velocities),
        "angular_velocities": tuple(env.angular_velocities),
    }
    assert {key: given[key] for key in expected} == expected
