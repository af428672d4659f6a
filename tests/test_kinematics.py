import math

import torch

from failsafe_nav.sim.kinematics import unicycle_step, wrap_angle


def test_straight_line_moves_v_dt_along_heading():
    pose = torch.tensor([[1.0, 2.0, math.pi / 2]])
    for _ in range(10):
        pose = unicycle_step(pose, torch.tensor([1.0]), torch.tensor([0.0]), 0.25)
    torch.testing.assert_close(pose, torch.tensor([[1.0, 4.5, math.pi / 2]]), atol=1e-5, rtol=0)


def test_full_circle_returns_to_start_with_radius_v_over_w():
    steps, w = 40, 2.0
    dt = 2 * math.pi / (w * steps)
    pose = torch.tensor([[0.0, 0.0, 0.0]])
    farthest = 0.0
    for _ in range(steps):
        pose = unicycle_step(pose, torch.tensor([1.0]), torch.tensor([w]), dt)
        farthest = max(farthest, float(pose[0, :2].norm()))
    torch.testing.assert_close(pose, torch.zeros(1, 3), atol=1e-5, rtol=0)
    assert abs(farthest - 2 * 1.0 / w) < 1e-3  # the diameter of a 0.5 m circle


def test_exact_arc_matches_fine_euler_integration():
    pose = torch.tensor([[0.0, 0.0, 0.3]])
    exact = unicycle_step(pose, torch.tensor([1.0]), torch.tensor([-1.0]), 0.5)
    euler = pose.clone()
    for _ in range(10000):
        euler = torch.stack(
            [euler[:, 0] + 5e-5 * euler[:, 2].cos(), euler[:, 1] + 5e-5 * euler[:, 2].sin(), euler[:, 2] - 5e-5], -1
        )
    torch.testing.assert_close(exact, euler, atol=1e-4, rtol=0)


def test_wrap_angle_range():
    angles = torch.tensor([-3 * math.pi, -math.pi, 0.0, math.pi, 2.5 * math.pi])
    wrapped = wrap_angle(angles)
    assert bool(((wrapped >= -math.pi) & (wrapped < math.pi)).all())
    torch.testing.assert_close(
        wrapped, torch.tensor([-math.pi, -math.pi, 0.0, -math.pi, 0.5 * math.pi]), atol=1e-5, rtol=0
    )
