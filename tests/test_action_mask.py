"""The one-step safety mask (``agent.action_mask``, transforms/action_mask.py)."""

import math

import pytest
import torch
from torchrl.modules import EGreedyModule

from failsafe_nav import load_config, make_env
from failsafe_nav.transforms.action_mask import ACTION_MASK, clearances, escape_loops, in_view, safe_actions

NOISELESS = [
    "env.motion_noise.v_std=0",
    "env.motion_noise.w_std=0",
    "env.sensor_noise.range_std=0",
    "env.sensor_noise.bearing_std=0",
]


def test_the_escape_circles_and_the_mask_forbid_the_steps_with_no_clear_way_on():
    table = torch.tensor([[1.0, 0.0], [1.0, math.pi / 2], [1.0, -math.pi / 2]])  # straight, left, right
    ends, centres, radii = loops = escape_loops(table, 1.0)
    r = 2 / math.pi  # 1 m/s at pi/2 rad/s
    torch.testing.assert_close(ends, torch.tensor([[1.0, 0.0], [r, r], [r, -r]]))
    torch.testing.assert_close(radii, torch.tensor([r, r]))
    # after the straight step: the left circle's centre r to the left of (1, 0), the right one's to the right
    torch.testing.assert_close(centres[0], torch.tensor([[1.0, r], [1.0, -r]]))
    # after the left quarter turn (heading pi/2) holding left goes on around the same circle
    torch.testing.assert_close(centres[1, 0], torch.tensor([0.0, r]), atol=1e-6, rtol=0)
    visible = torch.tensor([[True, True]])
    # a landmark 1.2 m straight ahead: the straight step ends within 0.5 m of it; both turns go round clear
    ranges, bearings = torch.tensor([[1.2, 3.0]]), torch.tensor([[0.0, math.pi]])
    assert safe_actions(ranges, bearings, visible, loops, 0.5).tolist() == [[False, True, True]]
    assert safe_actions(ranges, bearings, ~visible, loops, 0.5).tolist() == [[True, True, True]]  # unseen: no mask
    # one 2.1 m ahead: the straight step ends 1.1 m off; at 0.5 m both its circles pass clear, at 0.9 m
    # neither does (each comes within 0.63 m), while each turn's own circle keeps away
    one = (torch.tensor([[2.1]]), torch.tensor([[0.0]]), visible[:, :1])
    assert safe_actions(*one, loops, 0.5).tolist() == [[True, True, True]]
    assert safe_actions(*one, loops, 0.9).tolist() == [[False, True, True]]
    # cornered by one 0.3 m ahead: the straight step's circles pass 0.31 m from it, the turns' outer
    # circles 0.53 m; the actions that keep the most are allowed, or none when asked
    cornered = (torch.tensor([[0.3]]), torch.tensor([[0.0]]), visible[:, :1], loops)
    torch.testing.assert_close(clearances(*cornered)[0, 1], torch.tensor(1.163 - r), atol=1e-3, rtol=0)
    assert safe_actions(*cornered, 5.0).tolist() == [[False, True, True]]
    assert safe_actions(*cornered, 5.0, best_when_cornered=False).tolist() == [[False, False, False]]


@pytest.mark.parametrize("batch", [1, 7, 128])
def test_the_scan_cut_to_the_landmarks_in_view_gives_the_same_clearances_to_the_bit(batch, monkeypatch):
    """``in_view`` keeps K columns (the most landmarks a row sees) of a map's slots: every visible
    landmark of every row stays, and the clearances (and so the mask) equal the full scan's exactly."""
    table = torch.tensor([[1.0, -1.0], [1.0, -0.5], [1.0, 0.0], [1.0, 0.5], [1.0, 1.0]])
    loops = escape_loops(table, 0.25)
    generator = torch.Generator().manual_seed(batch)
    for share in (0.0, 0.05, 0.3, 1.0):  # none, a few, many and every slot in view
        ranges = torch.rand(batch, 50, generator=generator) * 6
        bearings = (torch.rand(batch, 50, generator=generator) - 0.5) * 6.3
        visible = torch.rand(batch, 50, generator=generator) < share
        cut = in_view(ranges, bearings, visible)
        assert cut[2].shape[-1] == max(int(visible.sum(-1).max()), 1)
        assert torch.equal(cut[2].sum(-1), visible.sum(-1))  # no visible landmark left out
        scan = (ranges, bearings, visible, loops)
        cut_clearances, cut_mask = clearances(*scan), safe_actions(*scan, 0.85)
        with monkeypatch.context() as every_slot:  # as computed before in_view: the whole scan
            every_slot.setattr("failsafe_nav.transforms.action_mask.in_view", lambda *whole: whole)
            assert torch.equal(cut_clearances, clearances(*scan))
            assert torch.equal(cut_mask, safe_actions(*scan, 0.85))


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
        assert int(hits.sum()) == 0
        # and never cornered: some action was safe at every step, from the robot's own scan
        loops = escape_loops(base.action_table, base.dt)
        scan = (data[key][first_episode] for key in ("landmark_range", "landmark_bearing", "landmark_visible"))
        mask = safe_actions(*scan, loops, clearance + 0.25, best_when_cornered=False)
        assert bool(mask.any(-1).all())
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


def test_weights_trained_without_the_mask_act_behind_it_when_the_env_carries_it():
    from omegaconf import OmegaConf

    from failsafe_nav.agents.dqn import DQNAgent
    from failsafe_nav.training.checkpoint import policy_from_checkpoint

    plain = load_config(["agent.hidden_sizes=[16]"])
    agent = DQNAgent(plain.agent, 74, make_env(plain, num_envs=1).action_spec_unbatched, "cpu")
    state = {"config": OmegaConf.to_container(plain, resolve=True), "actor": agent.actor.state_dict()}
    shielded = make_env(load_config(["agent.hidden_sizes=[16]", "agent.action_mask=true"]), num_envs=4)
    policy = policy_from_checkpoint(state, env=shielded)
    assert ACTION_MASK in policy.in_keys
    td = shielded.reset().set(ACTION_MASK, torch.tensor([[False, False, False, True, False]] * 4))
    assert policy(td)["action"].tolist() == [3, 3, 3, 3]
    assert ACTION_MASK not in policy_from_checkpoint(state, env=make_env(plain, num_envs=4)).in_keys
