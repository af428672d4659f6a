import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from failsafe_nav import load_config, make_env
from failsafe_nav.pipeline import make_base_env


@pytest.mark.parametrize("num_envs", [1, 64])
def test_specs_of_bare_env_and_full_chain(cfg, num_envs):
    check_env_specs(make_base_env(cfg, num_envs=num_envs))
    env = make_env(cfg, num_envs=num_envs)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].shape == (num_envs, 74) and td["observation"].dtype == torch.float32
    assert env.action_spec_unbatched.n == 5


def test_partial_reset_changes_only_flagged_rows(cfg):
    env = make_env(cfg, num_envs=6, seed=3)
    td = env.reset()
    td["action"] = torch.full((6,), 2)
    td = env.step(td)["next"]
    base = env.base_env
    landmarks_before, pose_before = base.landmarks.clone(), base.pose.clone()
    flags = torch.tensor([True, False, False, True, False, False])[:, None]
    td.set("_reset", flags)
    out = env.reset(td)
    keep = ~flags[:, 0]
    torch.testing.assert_close(base.landmarks[keep], landmarks_before[keep])
    torch.testing.assert_close(out["pose"][keep], pose_before[keep])
    assert bool((out["step_count"][keep] == 1).all()) and bool((out["step_count"][~keep] == 0).all())
    assert not torch.equal(base.landmarks[~keep], landmarks_before[~keep])


@pytest.mark.parametrize("overrides", [[], ["localiser=particle_filter", "env.observe_uncertainty=true"]])
def test_a_partial_reset_computes_the_observation_of_its_rows_only_and_gets_the_same_numbers(overrides):
    env = make_env(load_config(overrides), num_envs=24, seed=3)
    td = env.reset()
    td = env.step(td.set("action", torch.full((24,), 2)))["next"]
    stepped = td["observation"].clone()
    flags = (torch.arange(24) % 3 == 0)[:, None]
    goal, binning = env.transform[1], env.transform[2]
    binned, call = [], binning._call
    binning._call = lambda part: binned.append(part.batch_size[0]) or call(part)
    out = env.reset(td.set("_reset", flags))
    binning._call = call
    assert binned == [8]  # the eight rows being reset, not the batch
    keep = ~flags[:, 0]
    everywhere = binning._call(goal._call(out.clone()))  # the same transforms over every row
    assert torch.equal(out["observation"], everywhere["observation"])
    assert torch.equal(out["goal_distance"], everywhere["goal_distance"])
    assert torch.equal(out["observation"][keep], stepped[keep])  # rows left alone keep their step
    assert not torch.equal(out["observation"][~keep], stepped[~keep])


def test_same_seed_same_episodes_and_noise(cfg):
    def rollout(seed):
        env = make_env(cfg, num_envs=4, seed=seed)
        return env.rollout(30, break_when_any_done=False, policy=lambda td: td.set("action", torch.full((4,), 3)))

    a, b, c = rollout(5), rollout(5), rollout(6)
    torch.testing.assert_close(a["next", "pose"], b["next", "pose"], atol=0, rtol=0)
    assert not torch.equal(a["pose"][:, 0], c["pose"][:, 0])


def test_noise_makes_truth_differ_from_commanded_odometry(cfg):
    env = make_base_env(cfg, num_envs=16, seed=0)
    td = env.reset()
    start = td["pose"].clone()
    for _ in range(20):
        td = env.step(td.set("action", torch.full((16,), 2)))["next"]
    assert bool((td["odometry"] == torch.tensor([1.0, 0.0])).all())
    straight = start[:, :2] + 20 * 0.25 * torch.stack([start[:, 2].cos(), start[:, 2].sin()], -1)
    drift = (td["pose"][:, :2] - straight).norm(dim=-1)
    assert float(drift.mean()) > 0.01


def test_noise_off_odometry_integrates_to_truth(cfg):
    from failsafe_nav import load_config

    quiet = load_config(["env.motion_noise.v_std=0", "env.motion_noise.w_std=0", "localiser=dead_reckoning"])
    env = make_env(quiet, num_envs=8, seed=1)
    actions = torch.randint(0, 5, (25, 8), generator=torch.Generator().manual_seed(0))
    td = env.reset()
    for t in range(25):
        td = env.step(td.set("action", actions[t]))["next"]
        torch.testing.assert_close(td["pose_estimate"], td["pose"], atol=1e-4, rtol=0)


def test_action_index_is_linear_times_angular_count(cfg):
    from failsafe_nav import load_config

    two = load_config(["env.linear_velocities=[0.5,1.0]"])
    env = make_base_env(two, num_envs=1)
    assert env.num_actions == 10
    torch.testing.assert_close(env.action_table[2], torch.tensor([0.5, 0.0]))
    torch.testing.assert_close(env.action_table[1 * 5 + 3], torch.tensor([1.0, 1.0]))
    torch.testing.assert_close(make_base_env(cfg, num_envs=1).action_table[3], torch.tensor([1.0, 1.0]))


def test_collision_when_centre_enters_a_disc_or_leaves_bounds(cfg):
    env = make_base_env(cfg, num_envs=3, seed=0)
    env.reset()
    env.landmarks.zero_()
    env.landmark_mask.zero_()
    env.landmarks[:, 0] = torch.tensor([10.0, 10.0])
    env.landmark_mask[:, 0] = True
    env.bounds[:] = torch.tensor([0.0, 0.0, 30.0, 30.0])
    env.v_std = env.w_std = 0.0
    # row 0 ends 1.05 m from the centre (clear), row 1 ends 0.95 m (hit), row 2 leaves the bounds
    env.pose[:] = torch.tensor([[8.70, 10.0, 0.0], [8.80, 10.0, 0.0], [29.9, 5.0, 0.0]])
    out = env.step(TensorDict({"action": torch.full((3,), 2)}, [3]))["next"]
    assert out["collision"][:, 0].tolist() == [False, True, True]
    assert out["terminated"][:, 0].tolist() == [False, True, True]
    env.robot_radius = 0.2
    env.pose[:] = torch.tensor([[8.60, 10.0, 0.0], [8.5, 10.0, 0.0], [5.0, 5.0, 0.0]])
    out = env.step(TensorDict({"action": torch.full((3,), 2)}, [3]))["next"]
    assert out["collision"][:, 0].tolist() == [True, False, False]


def test_a_reset_leaves_the_terminal_step_of_the_previous_episode_intact(cfg):
    env = make_env(cfg, num_envs=8, seed=0)
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    checked = 0
    for _ in range(60):
        td["action"] = torch.randint(0, 5, (8,), generator=gen)
        full, td = env.step_and_maybe_reset(td)
        done = full["next", "done"].squeeze(-1)
        pose_at_step = full["next", "pose"][done].clone()
        torch.testing.assert_close(full["next", "pose_estimate"][done], pose_at_step)  # ground truth
        if done.any():
            assert not torch.equal(td["pose"][done], pose_at_step)  # the new episode starts elsewhere
            checked += int(done.sum())
    assert checked > 3
