"""The one-step safety mask (``agent.action_mask``, transforms/action_mask.py)."""

import math

import pytest
import torch
from torchrl.modules import EGreedyModule

from failsafe_nav import load_config, make_env
from failsafe_nav.transforms.action_mask import ACTION_MASK, escape_paths, safe_actions

NOISELESS = [
    "env.motion_noise.v_std=0",
    "env.motion_noise.w_std=0",
    "env.sensor_noise.range_std=0",
    "env.sensor_noise.bearing_std=0",
]


def test_escape_paths_follow_the_arcs_and_the_mask_forbids_the_steps_with_no_clear_way_on():
    table = torch.tensor([[1.0, 0.0], [1.0, math.pi / 2], [1.0, -math.pi / 2]])  # straight, left, right
    paths = one_step = escape_paths(table, 1.0, 2)
    assert paths.shape == (3, 3, 2, 2)
    torch.testing.assert_close(one_step[0, :, 0], torch.tensor([[1.0, 0.0]] * 3))  # the first step is a's
    torch.testing.assert_close(paths[1, 1, 0], torch.tensor([2 / math.pi, 2 / math.pi]))  # a quarter circle
    torch.testing.assert_close(paths[1, 1, 1], torch.tensor([0.0, 4 / math.pi]), atol=1e-6, rtol=0)  # a half
    torch.testing.assert_close(paths[0, 0, 1], torch.tensor([2.0, 0.0]))  # straight on
    visible = torch.tensor([[True, True]])
    # a landmark 1.2 m straight ahead: the straight first step ends within 0.5 m of it; both turns are clear
    ranges, bearings = torch.tensor([[1.2, 3.0]]), torch.tensor([[0.0, math.pi]])
    assert safe_actions(ranges, bearings, visible, paths, 0.5).tolist() == [[False, True, True]]
    assert safe_actions(ranges, bearings, ~visible, paths, 0.5).tolist() == [[True, True, True]]  # unseen: no mask
    # one 2.1 m ahead: every first step is clear, and straight on hits it at the second; a turn after
    # a straight first step escapes, so only a path that is blocked all the way forbids its action
    far = safe_actions(torch.tensor([[2.1]]), torch.tensor([[0.0]]), visible[:, :1], paths, 0.5)
    assert far.tolist() == [[True, True, True]]
    assert safe_actions(torch.tensor([[2.1]]), torch.tensor([[0.0]]), visible[:, :1], paths[:, :1], 0.5).tolist() == [
        [False, True, True]  # with straight on as the only way on
    ]
    # nothing safe: every action allowed (the policy still has to choose)
    assert safe_actions(torch.tensor([[0.3]]), torch.tensor([[0.0]]), visible[:, :1], paths, 5.0).tolist() == [
        [True, True, True]
    ]


@pytest.mark.parametrize("masked", [True, False])
def test_a_random_policy_behind_the_mask_hits_no_landmark_it_could_avoid(masked):
    overrides = [*NOISELESS, "localiser=ground_truth", "map=clusters", f"agent.action_mask={str(masked).lower()}"]
    cfg = load_config(overrides)
    env = make_env(cfg, num_envs=64, seed=3, device="cpu")
    assert (ACTION_MASK in env.observation_spec.keys()) == masked
    explore = EGreedyModule(
        env.action_spec_unbatched, eps_init=1.0, eps_end=1.0, action_mask_key=ACTION_MASK if masked else None
    )
    base = env.base_env
    start = env.reset()
    landmarks, real = base.landmarks.clone(), base.landmark_mask.clone()  # the first episodes' maps
    policy = lambda td: explore(td.set("action", torch.zeros(64, dtype=torch.long)))  # noqa: E731
    data = env.rollout(60, policy, auto_reset=False, tensordict=start, break_when_any_done=False)
    done = data["next", "done"].squeeze(-1)
    first_episode = (done.cumsum(-1) - done.int()) == 0  # up to and including each env's first end
    # a landmark hit: the true centre inside the clearance at a step's end (the simulator's test)
    clearance = base.landmark_radius + base.robot_radius
    gap = torch.linalg.vector_norm(data["next", "pose"][..., None, :2] - landmarks[:, None], dim=-1)
    hits = (gap.masked_fill(~real[:, None], 1e9).min(-1).values < clearance) & first_episode  # (B, T)
    if masked:
        chose = data[ACTION_MASK].gather(-1, data["action"][..., None]).squeeze(-1)
        assert bool(chose[first_episode].all())  # every action taken was allowed
        avoidable = hits & ~data[ACTION_MASK].all(-1)  # a hit where some action was safe
        assert int(avoidable.sum()) == 0
    else:
        assert int(hits.sum()) > 0  # the unmasked random walk does hit landmarks here


@pytest.mark.slow
def test_a_masked_agent_trains_evaluates_and_loads_with_its_mask(tmp_path):
    import json

    from failsafe_nav.training.checkpoint import load_policy
    from failsafe_nav.training.trainer import Trainer
    from tests.helpers import quiet_overrides

    cfg = load_config(quiet_overrides(tmp_path, "agent.action_mask=true", "map=clusters", "recorder=none"))
    Trainer(cfg, tmp_path).train()
    assert json.loads((tmp_path / "metrics.json").read_text())["config"]["agent"]["action_mask"] is True
    env = make_env(cfg, num_envs=4, device="cpu")
    policy = load_policy(tmp_path, env=env)
    assert ACTION_MASK in policy.in_keys
    td = env.reset()
    td.set(ACTION_MASK, torch.tensor([[False, False, True, False, False]] * 4))  # only straight on allowed
    assert policy(td)["action"].tolist() == [2, 2, 2, 2]
