"""The world group: departures of the simulated world from the filters' model."""

import math

import pytest
import torch

from failsafe_nav.config import ConfigError, load_config
from failsafe_nav.pipeline import make_base_env, make_env
from failsafe_nav.sim.kinematics import euler_step, unicycle_step
from failsafe_nav.training.snapshot import env_state

STRAIGHT = 2  # action index of (1 m/s, 0 rad/s) in the default action table
LEFT = 4  # (1 m/s, 2 rad/s)


def _quiet(world: str, *extra: str):
    """A noise-free sensor and motion, so what differs is the world option alone."""
    return load_config(
        [
            f"world={world}",
            "env.motion_noise.v_std=0",
            "env.motion_noise.w_std=0",
            "env.sensor_noise.range_std=0",
            "env.sensor_noise.bearing_std=0",
            *extra,
        ]
    )


def _step(env, action: int):
    td = env.reset()
    td["action"] = torch.full((env.num_envs,), action)
    return td, env.step(td)["next"]


def test_euler_step_goes_straight_then_turns():
    pose = torch.tensor([[1.0, 2.0, 0.5]])
    v, w = torch.tensor([1.0]), torch.tensor([2.0])
    out = euler_step(pose, v, w, 0.25)
    expected = torch.tensor([[1.0 + 0.25 * math.cos(0.5), 2.0 + 0.25 * math.sin(0.5), 1.0]])
    torch.testing.assert_close(out, expected)
    gap = torch.linalg.vector_norm(out[0, :2] - unicycle_step(pose, v, w, 0.25)[0, :2])
    assert 0.05 < float(gap) < 0.07  # about 6 cm per 0.25 s step at the sharpest turn (2 rad/s)


def test_euler_world_moves_the_robot_by_euler_steps():
    env = make_base_env(_quiet("euler"), num_envs=4)
    before, after = _step(env, LEFT)
    torch.testing.assert_close(after["pose"], euler_step(before["pose"], torch.ones(4), torch.full((4,), 2.0), 0.25))
    exact = make_base_env(_quiet("default"), num_envs=4)
    before, after = _step(exact, LEFT)
    torch.testing.assert_close(after["pose"], unicycle_step(before["pose"], torch.ones(4), torch.full((4,), 2.0), 0.25))


def test_speed_bias_is_drawn_per_episode_and_held_through_it():
    env = make_base_env(_quiet("biased"), num_envs=2000)
    td = env.reset()
    bias = env.speed_bias.clone()
    assert float(bias.std()) == pytest.approx(0.05, rel=0.1) and float(bias.abs().max()) <= 0.5
    for _ in range(3):
        before = td["pose"].clone()
        td["action"] = torch.full((2000,), STRAIGHT)
        td = env.step(td)["next"]
        travelled = torch.linalg.vector_norm(td["pose"][:, :2] - before[:, :2], dim=-1)
        torch.testing.assert_close(travelled, 0.25 * (1 + bias[:, 0]))  # v executed = (1 + b) * command
        torch.testing.assert_close(td["odometry"][:, 0], torch.ones(2000))  # odometry reports the command
    assert torch.equal(env.speed_bias, bias)
    assert "speed_bias" in env_state(make_env(_quiet("biased"), num_envs=2))["base"]


def test_outliers_replace_the_configured_share_of_visible_readings():
    env = make_base_env(_quiet("outliers", "map=scatter"), num_envs=512)
    clean = make_base_env(_quiet("default", "map=scatter"), num_envs=512)
    noisy, truth = env.reset(), clean.reset()
    assert torch.equal(noisy["landmark_visible"], truth["landmark_visible"])  # same maps: nothing extra drawn before
    visible = truth["landmark_visible"]
    changed = (noisy["landmark_range"] - truth["landmark_range"]).abs() > 1e-6
    assert not (changed & ~visible).any()
    assert float(changed[visible].float().mean()) == pytest.approx(0.05, abs=0.01)


def test_the_default_world_draws_what_it_always_drew():
    """world=default adds no random draw and no arithmetic: a fixed rollout gives, to the last bit,
    the figures the simulator gave before the world group existed (measured on that commit, with
    the EKF-SLAM of that commit: standard Jacobians)."""
    before = ["localiser=ekf_slam", "localiser.jacobians=standard", "localiser.position_noise_std=0"]
    env = make_env(load_config(before), num_envs=8)
    td = env.reset()
    for t in range(15):
        td["action"] = torch.full((8,), t % 5)
        td = env.step(td)["next"]
    assert float(td["pose"].double().sum()) == 245.8123893737793
    assert float(td["pose_estimate"].double().sum()) == 246.00189644214697
    assert float(td["landmark_range"].double().sum()) == 88.94093829393387


@pytest.mark.parametrize(
    "override, match",
    [
        ("env.world.integration=rk4", "env.world.integration='rk4' is not allowed"),
        ("env.world.outlier_rate=1.5", "env.world.outlier_rate=1.5 is not allowed"),
        ("env.world.outlier_rate=1.0", r"env.world.outlier_rate=1.0 is not allowed: expected a number in \[0, 1\)"),
        ("env.world.speed_bias_std=-0.1", "env.world.speed_bias_std=-0.1 is not allowed"),
    ],
)
def test_bad_world_values_fail_naming_the_key(override, match):
    with pytest.raises(ConfigError, match=match):
        load_config([override])
