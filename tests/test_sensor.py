import math

import torch

from failsafe_nav.sim.sensor import observe_landmarks


def test_range_gate_is_inclusive_at_exactly_the_sensor_range():
    pose = torch.zeros(1, 3)
    landmarks = torch.tensor([[[5.0, 0.0], [5.001, 0.0], [0.0, -4.0]]])
    scan = observe_landmarks(pose, landmarks, torch.ones(1, 3, dtype=torch.bool), 5.0, 0.0, 0.0)
    assert scan.visible.tolist() == [[True, False, True]]
    torch.testing.assert_close(scan.range, torch.tensor([[5.0, 0.0, 4.0]]))
    torch.testing.assert_close(scan.bearing, torch.tensor([[0.0, 0.0, -math.pi / 2]]))


def test_bearing_is_in_robot_frame_and_wrapped():
    pose = torch.tensor([[0.0, 0.0, 3.0]])  # facing almost -x
    landmarks = torch.tensor([[[-1.0, -0.1], [0.0, 1.0]]])
    scan = observe_landmarks(pose, landmarks, torch.ones(1, 2, dtype=torch.bool), 5.0, 0.0, 0.0)
    expected = torch.tensor([math.atan2(-0.1, -1.0) - 3.0, math.pi / 2 - 3.0])
    expected = torch.remainder(expected + math.pi, 2 * math.pi) - math.pi
    torch.testing.assert_close(scan.bearing[0], expected)
    noisy = observe_landmarks(
        pose,
        landmarks.expand(500, -1, -1),
        torch.ones(500, 2, dtype=torch.bool),
        5.0,
        0.0,
        1.0,
        torch.Generator().manual_seed(0),
    )
    assert bool(((noisy.bearing >= -math.pi) & (noisy.bearing < math.pi)).all())


def test_padding_slots_are_never_visible():
    pose = torch.zeros(1, 3)
    landmarks = torch.zeros(1, 4, 2)  # padding sits at the robot's position
    mask = torch.tensor([[True, False, False, False]])
    scan = observe_landmarks(pose, landmarks + 1.0, mask, 5.0, 0.1, 0.1, torch.Generator().manual_seed(1))
    assert scan.visible.tolist() == [[True, False, False, False]]
    assert scan.range[0, 1:].abs().sum() == 0 and scan.bearing[0, 1:].abs().sum() == 0


def test_range_noise_has_the_configured_spread():
    pose = torch.zeros(4000, 3)
    landmarks = torch.tensor([[[3.0, 0.0]]]).expand(4000, 1, 2)
    scan = observe_landmarks(
        pose, landmarks, torch.ones(4000, 1, dtype=torch.bool), 5.0, 0.2, 0.0, torch.Generator().manual_seed(2)
    )
    assert abs(float(scan.range.std()) - 0.2) < 0.01
    assert abs(float(scan.range.mean()) - 3.0) < 0.01
