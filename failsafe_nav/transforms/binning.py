"""The paper's DQN state: landmarks binned by bearing, plus the relative goal."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform


def bin_landmarks(
    rng: torch.Tensor, bearing: torch.Tensor, visible: torch.Tensor, n_bins: int, sensor_range: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest range (B, n_bins) in m (``sensor_range`` where a bin is empty) and landmark count
    (B, n_bins) per bearing bin. Bin ``k`` covers bearings [-pi + k w, -pi + (k + 1) w), w = 2 pi / n_bins."""
    width = 2 * math.pi / n_bins
    index = ((bearing + math.pi) / width).long().clamp(0, n_bins - 1)
    far = torch.full((), sensor_range, dtype=rng.dtype, device=rng.device)
    nearest = torch.full((rng.shape[0], n_bins), sensor_range, dtype=rng.dtype, device=rng.device)
    nearest = nearest.scatter_reduce(1, index, torch.where(visible, rng.clamp_max(sensor_range), far), "amin")
    counts = torch.zeros_like(nearest).scatter_add_(1, index, visible.to(rng.dtype))
    return nearest, counts


class LandmarkBinning(Transform):
    """Writes ``observation`` (B, 2 n_bins + 2): nearest-landmark range per bin, landmark count
    per bin, goal distance, goal heading (the paper's 36 + 36 + 2 = 74 with ``n_bins=36``).

    With ``normalise`` (default) ranges are divided by ``sensor_range`` (so in [0, 1], 1 = empty
    bin), counts stay raw, the goal distance is divided by ``goal_distance_scale`` m and the goal
    heading by pi (so in [-1, 1)). Needs no pose: readings are already in the robot frame.
    """

    def __init__(self, n_bins: int = 36, sensor_range: float = 5.0, normalise: bool = True, goal_distance_scale: float = 10.0):
        super().__init__(
            in_keys=["landmark_range", "landmark_bearing", "landmark_visible", "goal_distance", "goal_heading"],
            out_keys=["observation"],
        )
        self.n_bins, self.sensor_range = int(n_bins), float(sensor_range)
        self.normalise, self.goal_distance_scale = bool(normalise), float(goal_distance_scale)

    @property
    def observation_size(self) -> int:
        return 2 * self.n_bins + 2

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        nearest, counts = bin_landmarks(
            next_tensordict.get("landmark_range"), next_tensordict.get("landmark_bearing"),
            next_tensordict.get("landmark_visible"), self.n_bins, self.sensor_range,
        )
        distance, heading = next_tensordict.get("goal_distance"), next_tensordict.get("goal_heading")
        if self.normalise:
            nearest = nearest / self.sensor_range
            distance = distance / self.goal_distance_scale
            heading = heading / math.pi
        next_tensordict.set("observation", torch.cat([nearest, counts, distance, heading], dim=-1))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec["observation"] = Unbounded(
            (*observation_spec.shape, self.observation_size), device=observation_spec.device
        )
        return observation_spec
