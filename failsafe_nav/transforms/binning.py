"""The paper's DQN state: landmarks binned by bearing, plus the relative goal."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from failsafe_nav.localisation.uncertainty import position_std
from failsafe_nav.transforms.rows import call_on_reset_rows


def bearing_bins(bearing: torch.Tensor, n_bins: int) -> torch.Tensor:
    """The bin (long, same shape) of each ``bearing`` in rad: bin ``k`` covers [-pi + k w, -pi + (k + 1) w),
    w = 2 pi / n_bins (bearings outside [-pi, pi) go to the end bins)."""
    return torch.add(bearing, math.pi).div_(2 * math.pi / n_bins).long().clamp_(0, n_bins - 1)


def bin_landmarks(
    ranges: torch.Tensor,
    bearing: torch.Tensor,
    visible: torch.Tensor,
    n_bins: int,
    sensor_range: float,
    normalise: bool = False,
    out: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest range (B, n_bins) in m (``sensor_range`` where a bin is empty; with ``normalise``
    in units of ``sensor_range``, so 1 where empty) and landmark count (B, n_bins) per bearing bin.
    Bin ``k`` covers bearings [-pi + k w, -pi + (k + 1) w), w = 2 pi / n_bins.

    ``out`` (B, 2 n_bins), if given, receives [nearest | counts], and the two returned are views
    of it (the env chain writes them straight into the observation)."""
    index = bearing_bins(bearing, n_bins)
    empty = 1.0 if normalise else sensor_range
    values = torch.where(visible, ranges.clamp_max(sensor_range), sensor_range)
    if normalise:  # dividing before the minimum gives the same numbers: division by sensor_range is monotone
        values = values.div_(sensor_range)
    if out is None:
        out = torch.empty(ranges.shape[0], 2 * n_bins, dtype=ranges.dtype, device=ranges.device)
    nearest, counts = out[:, :n_bins], out[:, n_bins:]
    nearest.fill_(empty).scatter_reduce_(1, index, values, "amin")
    counts.zero_().scatter_add_(1, index, visible.to(ranges.dtype))
    return nearest, counts


def observation_size(n_bins: int, observe_uncertainty: bool, observe_map: bool = False) -> int:
    """Entries of the DQN state: 2 per bin, the relative goal, 2 with ``observe_uncertainty`` and
    3 per bin with ``observe_map`` (:mod:`failsafe_nav.transforms.mapped_landmarks`)."""
    return 2 * n_bins + 2 + (2 if observe_uncertainty else 0) + (3 * n_bins if observe_map else 0)


def env_observation_size(env_cfg) -> int:
    """:func:`observation_size` of an ``env`` config section."""
    return observation_size(env_cfg.n_bins, bool(env_cfg.observe_uncertainty), bool(env_cfg.get("observe_map", False)))


class LandmarkBinning(Transform):
    """Writes ``observation`` (B, 2 n_bins + 2): nearest-landmark range per bin, landmark count
    per bin, goal distance, goal heading (the paper's 36 + 36 + 2 = 74 with ``n_bins=36``).

    With ``normalise`` (default) ranges are divided by ``sensor_range`` (so in [0, 1], 1 = empty
    bin), counts stay raw, the goal distance is divided by ``goal_distance_scale`` m and the goal
    heading by pi (so in [-1, 1)). Needs no pose: readings are already in the robot frame.

    With ``observe_uncertainty`` two entries follow: the belief's largest position standard
    deviation (from ``pose_covariance``) over ``uncertainty_scale`` m, clipped to [0, 1], and the
    effective-sample-size fraction (``effective_sample_fraction``, 1 for localisers without
    particles). Every localiser writes the covariance, so a policy trained with them can be
    evaluated under any other.
    """

    optional_in_keys = ("effective_sample_fraction",)  # read where the localiser writes it

    def __init__(
        self,
        n_bins: int = 36,
        sensor_range: float = 5.0,
        normalise: bool = True,
        goal_distance_scale: float = 10.0,
        observe_uncertainty: bool = False,
        uncertainty_scale: float = 1.0,
    ):
        in_keys = ["landmark_range", "landmark_bearing", "landmark_visible", "goal_distance", "goal_heading"]
        super().__init__(
            in_keys=in_keys + (["pose_covariance"] if observe_uncertainty else []), out_keys=["observation"]
        )
        self.n_bins, self.sensor_range = int(n_bins), float(sensor_range)
        self.normalise, self.goal_distance_scale = bool(normalise), float(goal_distance_scale)
        self.observe_uncertainty, self.uncertainty_scale = bool(observe_uncertainty), float(uncertainty_scale)

    @property
    def observation_size(self) -> int:
        return observation_size(self.n_bins, self.observe_uncertainty)

    def uncertainty_entries(self, tensordict: TensorDictBase) -> torch.Tensor:
        """(B, 2): normalised, clipped position std and effective-sample-size fraction."""
        spread = (position_std(tensordict.get("pose_covariance")) / self.uncertainty_scale).clamp(0.0, 1.0)
        fraction = tensordict.get("effective_sample_fraction", None)
        if fraction is None:
            fraction = torch.ones_like(spread)
        return torch.cat([spread, fraction.to(spread.dtype)], -1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        ranges = next_tensordict.get("landmark_range")
        n = self.n_bins
        # one buffer written in place, not a concatenation of parts: at B = 1024 each op costs microseconds
        observation = torch.empty(ranges.shape[0], self.observation_size, dtype=ranges.dtype, device=ranges.device)
        bin_landmarks(
            ranges,
            next_tensordict.get("landmark_bearing"),
            next_tensordict.get("landmark_visible"),
            n,
            self.sensor_range,
            self.normalise,
            out=observation[:, : 2 * n],
        )
        distance, heading = next_tensordict.get("goal_distance"), next_tensordict.get("goal_heading")
        if self.normalise:
            torch.div(distance, self.goal_distance_scale, out=observation[:, 2 * n : 2 * n + 1])
            torch.div(heading, math.pi, out=observation[:, 2 * n + 1 : 2 * n + 2])
        else:
            observation[:, 2 * n : 2 * n + 1] = distance
            observation[:, 2 * n + 1 : 2 * n + 2] = heading
        if self.observe_uncertainty:
            observation[:, 2 * n + 2 :] = self.uncertainty_entries(next_tensordict)
        next_tensordict.set("observation", observation)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return call_on_reset_rows(self, tensordict, tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec["observation"] = Unbounded(
            (*observation_spec.shape, self.observation_size), device=observation_spec.device
        )
        return observation_spec
