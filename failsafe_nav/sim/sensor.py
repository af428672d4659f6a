"""Range-bearing landmark sensor, batched over envs and landmark slots."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from failsafe_nav.sim.kinematics import wrap_angle


@dataclass
class LandmarkMeasurement:
    """One scan: per landmark slot ``range`` (m), ``bearing`` (rad, robot frame, in [-pi, pi))
    and ``visible``. Hidden slots hold range 0 and bearing 0. ``true_range`` (m, noise-free,
    every slot) is truth for the simulator's own use (collisions), never for the robot."""

    range: torch.Tensor  # (B, L)
    bearing: torch.Tensor  # (B, L)
    visible: torch.Tensor  # (B, L) bool
    true_range: torch.Tensor  # (B, L)


def true_range_bearing(pose: torch.Tensor, landmarks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Noise-free range (m) and bearing (rad) from ``pose`` (B, 3) to ``landmarks`` (B, L, 2)."""
    delta = landmarks - pose[:, None, :2]
    ranges = torch.linalg.vector_norm(delta, dim=-1)
    bearing = wrap_angle(torch.atan2(delta[..., 1], delta[..., 0]) - pose[:, None, 2])
    return ranges, bearing


def observe_landmarks(
    pose: torch.Tensor,
    landmarks: torch.Tensor,
    landmark_mask: torch.Tensor,
    sensor_range: float,
    range_std: float,
    bearing_std: float,
    generator: torch.Generator | None = None,
) -> LandmarkMeasurement:
    """Measure every real landmark whose true range is within ``sensor_range`` (m, inclusive).

    Gaussian noise of ``range_std`` (m) and ``bearing_std`` (rad) is added to visible slots;
    ranges are clamped at 0 and bearings re-wrapped after the noise.
    """
    true_range, bearing = true_range_bearing(pose, landmarks)
    ranges = true_range
    visible = landmark_mask & (ranges <= sensor_range)
    if range_std > 0:
        ranges = ranges + range_std * torch.randn(ranges.shape, generator=generator, device=ranges.device)
        ranges = ranges.clamp_min(0.0)
    if bearing_std > 0:
        bearing = bearing + bearing_std * torch.randn(bearing.shape, generator=generator, device=bearing.device)
        bearing = wrap_angle(bearing)
    zero = torch.zeros((), device=ranges.device)
    return LandmarkMeasurement(
        range=torch.where(visible, ranges, zero),
        bearing=torch.where(visible, bearing, zero),
        visible=visible,
        true_range=true_range,
    )


def add_outliers(
    scan: LandmarkMeasurement, rate: float, sensor_range: float, generator: torch.Generator | None = None
) -> LandmarkMeasurement:
    """Replace each visible reading, with probability ``rate``, by an outlier: range uniform in
    [0, ``sensor_range``] m and bearing uniform in [-pi, pi) rad (a false return a filter must
    survive). ``true_range`` is left alone: collisions stay real."""
    shape, device = scan.range.shape, scan.range.device
    hit = scan.visible & (torch.rand(shape, generator=generator, device=device) < rate)
    fake_range = sensor_range * torch.rand(shape, generator=generator, device=device)
    fake_bearing = (2 * torch.rand(shape, generator=generator, device=device) - 1) * torch.pi
    return LandmarkMeasurement(
        range=torch.where(hit, fake_range, scan.range),
        bearing=torch.where(hit, fake_bearing, scan.bearing),
        visible=scan.visible,
        true_range=scan.true_range,
    )
