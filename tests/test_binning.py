import math

import torch

from failsafe_nav.transforms.binning import bin_landmarks


def test_bin_edges_empty_bins_and_two_landmarks_in_one_bin():
    width = 2 * math.pi / 36
    bearing = torch.tensor([[-math.pi, -math.pi + width - 1e-4, -math.pi + width, 0.0, 0.01, math.pi - 1e-4]])
    ranges = torch.tensor([[1.0, 2.0, 3.0, 4.0, 2.5, 0.5]])
    visible = torch.ones(1, 6, dtype=torch.bool)
    nearest, counts = bin_landmarks(ranges, bearing, visible, 36, 5.0)
    assert nearest.shape == counts.shape == (1, 36)
    assert counts[0, 0] == 2 and nearest[0, 0] == 1.0  # two in bin 0, nearest wins
    assert counts[0, 1] == 1 and nearest[0, 1] == 3.0  # exactly on an edge goes to the upper bin
    assert counts[0, 18] == 2 and nearest[0, 18] == 2.5  # bearing 0 starts bin 18
    assert counts[0, 35] == 1 and nearest[0, 35] == 0.5
    empty = torch.ones(36, dtype=torch.bool)
    empty[[0, 1, 18, 35]] = False
    assert bool((nearest[0, empty] == 5.0).all()) and bool((counts[0, empty] == 0).all())


def test_hidden_slots_do_not_count():
    ranges = torch.tensor([[1.0, 0.0]])
    bearing = torch.tensor([[0.5, 0.0]])
    visible = torch.tensor([[False, False]])
    nearest, counts = bin_landmarks(ranges, bearing, visible, 8, 5.0)
    assert counts.sum() == 0 and bool((nearest == 5.0).all())


def test_observation_layout_of_the_full_chain(cfg):
    from failsafe_nav import make_env

    env = make_env(cfg, num_envs=4)
    td = env.reset()
    obs = td["observation"]
    assert obs.shape == (4, 74)
    counts = obs[:, 36:72]
    torch.testing.assert_close(counts.sum(-1), td["landmark_visible"].sum(-1).float())
    torch.testing.assert_close(obs[:, 72], td["goal_distance"][:, 0] / cfg.env.goal_distance_scale)
    torch.testing.assert_close(obs[:, 73], td["goal_heading"][:, 0] / math.pi)
    assert bool(((obs[:, :36] >= 0) & (obs[:, :36] <= 1)).all())
