"""Evaluation as one rollout plus reductions: what the rollout keeps, and the reductions read only it."""

import pytest
import torch
from torchrl.envs import TransformedEnv

from failsafe_nav.config import load_config
from failsafe_nav.evaluation import run_episodes
from failsafe_nav.evaluation.localisation import localisation_records
from failsafe_nav.evaluation.outcomes import OUTCOMES, outcome_records
from failsafe_nav.evaluation.rollout import at_end, rollout, step_sum
from failsafe_nav.pipeline import make_env
from failsafe_nav.transforms.reward import reward_of

EPISODES, SEED, MAX_STEPS = 16, 3, 60


class Straight:
    """Always straight on (the middle of the five turn rates): episodes end at different steps."""

    def __call__(self, td):
        td["action"] = torch.full((td.batch_size[0],), 2, dtype=torch.long)
        return td


@pytest.fixture(scope="module")
def env():
    cfg = load_config(["localiser=ekf_slam", "recorder=none", f"env.max_steps={MAX_STEPS}"])
    env = make_env(cfg, num_envs=EPISODES, seed=SEED)
    yield env
    env.close()


def test_the_rollout_stacks_every_step_and_masks_the_ended_rows(env):
    episodes = rollout(env, Straight(), SEED, MAX_STEPS)
    steps = episodes["steps"]
    active, done = steps["active"], steps["done"].squeeze(-1)
    assert steps.batch_size[0] == EPISODES and episodes["reset"].batch_size == torch.Size([EPISODES])
    assert active[:, 0].all()
    ended_at = (done & active).long().argmax(1)  # each row's last step
    for row in range(EPISODES):  # active exactly up to and including the row's own ending step
        assert active[row, : ended_at[row] + 1].all() and not active[row, ended_at[row] + 1 :].any()
    assert int(ended_at.max()) == steps.batch_size[1] - 1  # stepped until the last row ended, no further
    assert len(set(ended_at.tolist())) > 1  # the rows did end at different steps
    assert "observation" not in steps.keys() and "pose_covariance" in steps.keys()


def test_the_records_are_functions_of_the_rollout_alone(env):
    reward = reward_of(env)
    episodes = rollout(env, Straight(), SEED, MAX_STEPS)
    records = {**outcome_records(episodes, env, reward), **localisation_records(episodes, reward.goal_tolerance)}
    again = run_episodes(env, Straight(), SEED, MAX_STEPS)  # a fresh rollout of the same seed
    for key, value in records.items():
        torch.testing.assert_close(again[key], value, rtol=0, atol=0, equal_nan=True, msg=key)
    ended_at = (episodes["steps"]["done"].squeeze(-1) & episodes["steps"]["active"]).long().argmax(1)
    assert torch.equal(records["length"], (ended_at + 1).float())
    # a declared probability exactly where the robot declared (success or false goal)
    declared = (records["outcome"] == OUTCOMES.index("success")) | (records["outcome"] == OUTCOMES.index("false_goal"))
    assert torch.equal(~torch.isnan(records["declared_probability"]), declared)


def test_step_sum_is_the_running_total_bit_for_bit():
    values = torch.rand(7, 300, generator=torch.Generator().manual_seed(0)) * 0.37
    running = torch.zeros(7)
    for t in range(300):
        running += values[:, t]
    assert torch.equal(step_sum(values), running)
    assert not torch.equal(values.sum(1), running)  # torch's own sum orders the additions otherwise


def test_at_end_picks_the_ending_step_and_the_default_where_none():
    values = torch.arange(12.0).reshape(3, 4)
    ended = torch.tensor([[False, True, False, False], [False, False, False, False], [True, False, False, False]])
    assert at_end(values, ended, -1.0).tolist() == [1.0, -1.0, 8.0]


def test_an_env_without_a_reward_is_refused_in_one_line(env):
    bare = TransformedEnv(env.base_env)
    with pytest.raises(ValueError, match="needs a FailsafeReward"):
        run_episodes(bare, Straight(), SEED, MAX_STEPS)
    with pytest.raises(ValueError, match="at least one step"):
        rollout(env, Straight(), SEED, 0)
