"""Range-bearing landmark sensor, batched over envs and landmark slots."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from failsafe_nav.sim.kinematics import wrap_angle


@dataclass
class LandmarkMeasurement:
    """One scan: per landmark slot ``range`` (m), ``bearing`` (rad, robot frame, in [-pi, pi))
    and ``visible``. Hidden slots hold range 0 and bearing 0."""

    range: torch.Tensor  # (B, L)
    bearing: torch.Tensor  # (B, L)
    visible: torch.Tensor  # (B, L) bool


def true_range_bearing(pose: torch.Tensor, landmarks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Noise-free range (m) and bearing (rad) from ``pose`` (B, 3) to ``landmarks`` (B, L, 2)."""
    delta = landmarks - pose[:, None, :2]
    rng = torch.linalg.vector_norm(delta, dim=-1)
    bearing = wrap_angle(torch.atan2(delta[..., 1], delta[..., 0]) - pose[:, None, 2])
    return rng, bearing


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
    rng, bearing = true_range_bearing(pose, landmarks)
    visible = landmark_mask & (rng <= sensor_range)
    if range_std > 0:
        rng = rng + range_std * torch.randn(rng.shape, generator=generator, device=rng.device)
        rng = rng.clamp_min(0.0)
    if bearing_std > 0:
        bearing = bearing + bearing_std * torch.randn(bearing.shape, generator=generator, device=bearing.device)
        bearing = wrap_angle(bearing)
    zero = torch.zeros((), device=rng.device)
    return LandmarkMeasurement(
        range=torch.where(visible, rng, zero),
        bearing=torch.where(visible, bearing, zero),
        visible=visible,
    )


def _distances(points: torch.Tensor, landmarks: torch.Tensor) -> torch.Tensor:
    """Exact pairwise distances (B, N, L) between ``points`` (B, N, 2) and ``landmarks`` (B, L, 2)."""
    return torch.cdist(points, landmarks, compute_mode="donot_use_mm_for_euclid_dist")


def nearest_landmark_distance(points: torch.Tensor, landmarks: torch.Tensor, landmark_mask: torch.Tensor) -> torch.Tensor:
    """Distance (m) from ``points`` (B, ..., 2) to the nearest real landmark centre; inf with none."""
    flat = points.reshape(points.shape[0], -1, 2)
    if landmarks.shape[1] == 0:
        return torch.full(points.shape[:-1], float("inf"), device=points.device)
    dist = _distances(flat, landmarks).masked_fill(~landmark_mask[:, None, :], float("inf"))
    return dist.amin(dim=-1).reshape(points.shape[:-1])


def count_in_range(points: torch.Tensor, landmarks: torch.Tensor, landmark_mask: torch.Tensor, sensor_range: float) -> torch.Tensor:
    """Number of real landmarks within ``sensor_range`` (m) of ``points`` (B, ..., 2)."""
    flat = points.reshape(points.shape[0], -1, 2)
    if landmarks.shape[1] == 0:
        return torch.zeros(points.shape[:-1], dtype=torch.long, device=points.device)
    inside = (_distances(flat, landmarks) <= sensor_range) & landmark_mask[:, None, :]
    return inside.sum(-1).reshape(points.shape[:-1])
