import torch
from tensordict import TensorDict

from failsafe_nav.transforms.reward import FailsafeReward


def _step(reward, visible, collision, previous, distance, true_gap):
    b = len(visible)
    slots = torch.zeros(b, 4, dtype=torch.bool)
    for i, n in enumerate(visible):
        slots[i, :n] = True
    now = TensorDict({"goal_distance": torch.tensor(previous)[:, None]}, [b])
    pose = torch.zeros(b, 3)
    goal = torch.stack([torch.tensor(true_gap), torch.zeros(b)], -1)
    nxt = TensorDict(
        {
            "landmark_visible": slots,
            "collision": torch.tensor(collision)[:, None],
            "goal_distance": torch.tensor(distance)[:, None],
            "pose": pose,
            "goal": goal,
            "terminated": torch.zeros(b, 1, dtype=torch.bool),
            "done": torch.zeros(b, 1, dtype=torch.bool),
        },
        [b],
    )
    return reward._step(now, nxt)


def test_each_branch_and_the_papers_precedence():
    reward = FailsafeReward()
    out = _step(
        reward,
        visible=[1, 3, 3, 3, 1, 1, 3],
        collision=[False, True, False, False, True, False, True],
        previous=[5.0, 5.0, 0.7, 5.0, 5.0, 0.6, 0.6],
        distance=[4.75, 4.75, 0.3, 4.75, 4.75, 0.3, 0.3],
        true_gap=[4.75, 4.75, 0.3, 4.75, 4.75, 0.3, 0.3],
    )
    assert out["reward"][:, 0].tolist() == [-300.0, -300.0, 600.0, 2.5, -300.0, -300.0, -300.0]
    assert out["lost"][:, 0].tolist() == [True, False, False, False, True, True, False]
    assert out["terminated"][:, 0].tolist() == [True, True, True, False, True, True, True]
    assert out["reward"].shape == (7, 1)
    # lost beats collision and goal; collision beats goal
    lost_vs_goal = _step(FailsafeReward(r_lost=-1.0, r_collision=-2.0), [0], [False], [0.6], [0.3], [0.3])
    assert lost_vs_goal["reward"].item() == -1.0
    collision_vs_goal = _step(FailsafeReward(r_lost=-1.0, r_collision=-2.0), [3], [True], [0.6], [0.3], [0.3])
    assert collision_vs_goal["reward"].item() == -2.0


def test_baseline_neither_penalises_nor_ends_on_lost():
    reward = FailsafeReward(penalise_lost=False, terminate_on_lost=False)
    out = _step(reward, [0], [False], [5.0], [4.8], [4.8])
    assert abs(out["reward"].item() - 2.0) < 1e-5
    assert out["lost"].item() and not out["terminated"].item() and not out["done"].item()


def test_lost_penalised_but_not_terminal_when_configured():
    out = _step(FailsafeReward(terminate_on_lost=False), [1], [False], [5.0], [4.8], [4.8])
    assert out["reward"].item() == -300.0 and not out["done"].item()


def test_success_needs_the_true_distance_not_the_belief():
    reward = FailsafeReward(goal_tolerance=0.5)
    # believed 0.3 m from the goal, truly 2.0 m (biased estimate) vs truly 0.2 m
    out = _step(reward, [3, 3], [False, False], [0.8, 0.8], [0.3, 0.3], [2.0, 0.2])
    assert out["reached_goal"][:, 0].tolist() == [True, True]
    assert out["done"][:, 0].tolist() == [True, True]
    assert out["success"][:, 0].tolist() == [False, True]
    assert out["reward"][:, 0].tolist() == [600.0, 600.0]
