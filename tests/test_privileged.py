"""The asymmetric critic's privileged state (transforms/privileged.py): its numbers, that only the
training chain writes it, and that PPO's critic reads it while the actor and ``best.pt`` do not."""

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from failsafe_nav import load_config, load_policy
from failsafe_nav.arguments import ConfigError
from failsafe_nav.pipeline import run_parts
from failsafe_nav.training.trainer import Trainer
from failsafe_nav.transforms.privileged import PRIVILEGED_STATE, privileged_size, privileged_state
from tests.test_teacher import ppo_overrides


def test_the_privileged_state_is_the_true_error_goal_and_nearest_landmarks_in_the_robots_frame():
    pose = torch.tensor([[0.0, 0.0, math.pi / 2]])  # facing +y
    estimate = torch.tensor([[0.1, 0.2, math.pi / 2 + 0.1]])
    goal = torch.tensor([[0.0, 5.0]])
    landmarks = torch.tensor([[[3.0, 0.0], [0.0, 1.0], [9.0, 9.0]]])
    mask = torch.tensor([[True, True, False]])  # the third slot is empty
    state = privileged_state(pose, estimate, goal, landmarks, mask, nearest=4, sensor_range=10.0)
    assert state.shape == (1, privileged_size(4)) == (1, 21)
    expected = [0.2, -0.1, 0.1 / math.pi]  # the estimate is 0.2 m ahead and 0.1 m to the right
    expected += [0.5, 0.0]  # the goal 5 m dead ahead (/ 10 m)
    expected += [0.1, 1.0, 0.0, 1.0]  # the nearest landmark 1 m ahead
    expected += [0.3, 0.0, -1.0, 1.0]  # then one 3 m to the right
    expected += [0.0] * 8  # the empty slot, and a fourth the map does not have
    assert state[0].tolist() == pytest.approx(expected, abs=1e-6)


def asymmetric(tmp_path, *extra):
    return load_config(ppo_overrides(tmp_path, "recorder=none", "agent.asymmetric_critic=true", *extra))


def test_only_the_training_chain_writes_the_privileged_state(tmp_path):
    cfg = asymmetric(tmp_path, "env.num_envs=4")
    parts = run_parts(cfg)
    training, other = parts.env(seed=1, training=True), parts.env(seed=1)
    assert PRIVILEGED_STATE not in other.observation_spec.keys()
    state = training.rollout(3)
    assert PRIVILEGED_STATE not in other.reset().keys()
    base = training.base_env
    last = state.get("next")[:, -1]
    expected = privileged_state(
        last.get("pose"),
        last.get("pose_estimate"),
        last.get("goal"),
        base.landmarks,
        base.landmark_mask,
        8,
        cfg.env.sensor_range,
    )
    assert torch.equal(last.get(PRIVILEGED_STATE), expected)
    assert float(expected[:, 8::4].sum()) > 0  # the maps have landmarks: their flags are set
    check_env_specs(training)  # the spec it declares is the key it writes


@pytest.mark.slow
def test_ppo_with_an_asymmetric_critic_trains_and_its_policy_reads_the_observation_alone(tmp_path):
    trainer = Trainer(asymmetric(tmp_path, "train.total_frames=1024"), tmp_path)
    assert trainer.agent.critic.in_keys == ["observation", PRIVILEGED_STATE]
    assert trainer.agent.actor.in_keys == ["observation"]
    summary = trainer.train()
    assert summary["train_frames"] == 1024
    assert load_policy(tmp_path).in_keys == ["observation"]  # no truth key reaches the student
    assert trainer.agent.critic.module[0].in_features == trainer.agent.observation_size + privileged_size(8)


def test_an_asymmetric_critic_is_a_ppo_option_with_a_positive_landmark_count():
    with pytest.raises(ConfigError, match="agent.privileged_nearest=0 is not allowed"):
        load_config(["agent=ppo", "agent.asymmetric_critic=true", "agent.privileged_nearest=0"])
