"""Behavioural checks of the task and the learner on seeded episodes."""

import pytest
from torchrl.envs.utils import RandomPolicy

from failsafe_nav import load_config, make_env
from failsafe_nav.evaluation import evaluate_policy
from failsafe_nav.testing.scripted import GoalSeekingPolicy

pytestmark = pytest.mark.slow  # trainings, subprocesses or sweeps: the slow tier


def test_driving_straight_at_the_goal_fails_on_default_maps():
    """Both skills matter: a landmark-blind goal seeker collides or gets lost in >= 1/3 of episodes."""
    cfg = load_config()
    env = make_env(cfg, num_envs=300, seed=0)
    summary, _ = evaluate_policy(env, GoalSeekingPolicy(cfg.env.angular_velocities, cfg.env.dt), 7, cfg.env.max_steps)
    assert summary["collision_rate"] + summary["lost_rate"] >= 1 / 3
    assert summary["collision_rate"] > 0.1 and summary["lost_rate"] > 0.05
    assert summary["success_rate"] > 0.05  # yet the goal is reachable


def test_short_training_beats_a_random_policy_on_the_same_episodes(tmp_path):
    from failsafe_nav.training.trainer import Trainer

    overrides = [
        "map=scatter",
        "map.min_landmarks=12",
        "map.max_landmarks=20",
        "reward=baseline",
        "env.min_goal_distance=4",
        "env.max_goal_distance=8",
        "env.max_steps=80",
        "agent.hidden_sizes=[128,128]",
        "agent.eps_anneal_frames=20000",
        "agent.lr=1e-3",
        "agent.updates_per_batch=16",
        "train.total_frames=50000",
        "agent.init_random_frames=2048",
        "train.validation_episodes=100",
        "train.validation_every_frames=0",
        "train.checkpoint_every_frames=0",
        "train.progress_bar=false",
        "logger=none",
    ]
    cfg = load_config(overrides)
    trainer = Trainer(cfg, tmp_path)
    learned = trainer.train()
    env = make_env(cfg, num_envs=100)
    random_summary, _ = evaluate_policy(
        env, RandomPolicy(env.action_spec), cfg.train.validation_seed, cfg.env.max_steps
    )
    assert random_summary["success_rate"] < 0.15
    assert learned["success_rate"] > random_summary["success_rate"] + 0.3
    assert learned["mean_return"] > random_summary["mean_return"] + 100
