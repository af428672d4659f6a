"""Sampling start poses and goals that a good policy can actually succeed from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from failsafe_nav.sim.maps.base import MapBatch


@dataclass
class EndpointRules:
    """What makes a start or goal valid.

    Both are at least ``clearance`` m from every landmark centre (the tightest turn has radius
    v / w_max = 0.5 m, so a start facing a 1 m disc closer than that is a collision no policy
    avoids), at least ``clearance`` m inside the bounds, and see at least ``min_visible``
    landmarks within ``sensor_range - visibility_margin`` m (or the robot is lost at step 0 or
    lost at the goal; the margin keeps it from losing them on its first move).
    Start-goal distance lies in [``min_distance``, ``max_distance``] m for sampled goals.
    """

    sensor_range: float = 5.0
    min_visible: int = 2
    visibility_margin: float = 1.0
    clearance: float = 2.0
    min_distance: float = 5.0
    max_distance: float = 12.0
    start_candidates: int = 16
    goal_candidates: int = 48


def _valid_points(points: torch.Tensor, maps: MapBatch, rules: EndpointRules) -> torch.Tensor:
    """(n, K) bool: candidate ``points`` (n, K, 2) far enough from obstacles and walls, seeing enough."""
    # The matrix-product form of cdist is ~1e-4 m accurate: ample for sampling, and fast.
    distance = torch.cdist(points, maps.landmarks).masked_fill(~maps.mask[:, None, :], float("inf"))  # (n, K, L)
    clear = distance.amin(-1) >= rules.clearance
    seen = (distance <= rules.sensor_range - rules.visibility_margin).sum(-1, dtype=torch.int32) >= rules.min_visible
    low, high = maps.bounds[:, None, :2] + rules.clearance, maps.bounds[:, None, 2:] - rules.clearance
    inside = ((points >= low) & (points <= high)).all(-1)
    return clear & seen & inside


def _first_valid(candidates: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    index = valid.to(torch.int8).argmax(1)
    chosen = candidates.gather(1, index[:, None, None].expand(-1, 1, candidates.shape[-1]))[:, 0]
    return chosen, valid.any(1)


def sample_endpoints(
    maps: MapBatch, rules: EndpointRules, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Start poses (n, 3), goals (n, 2) and ``ok`` (n,) for every map row.

    Fixed starts/goals of the map are checked by the same rules; rows where no valid pair was
    found have ``ok`` False and should get a new map.
    """
    n, device = maps.landmarks.shape[0], maps.landmarks.device
    low, high = maps.bounds[:, None, :2], maps.bounds[:, None, 2:]

    def uniform_points(k: int) -> torch.Tensor:
        return low + (high - low) * torch.rand(n, k, 2, generator=generator, device=device)

    candidates = uniform_points(rules.start_candidates)
    start_xy, start_ok = _first_valid(candidates, _valid_points(candidates, maps, rules))
    fixed_start_ok = _valid_points(maps.start[:, None, :2], maps, rules)[:, 0]
    start_xy = torch.where(maps.has_start[:, None], maps.start[:, :2], start_xy)
    start_ok = torch.where(maps.has_start, fixed_start_ok, start_ok)
    heading = (2 * torch.rand(n, generator=generator, device=device) - 1) * math.pi
    heading = torch.where(maps.has_start, maps.start[:, 2], heading)

    candidates = uniform_points(rules.goal_candidates)
    distance = torch.linalg.vector_norm(candidates - start_xy[:, None], dim=-1)
    in_band = (distance >= rules.min_distance) & (distance <= rules.max_distance)
    goal, goal_ok = _first_valid(candidates, _valid_points(candidates, maps, rules) & in_band)
    fixed_goal_ok = _valid_points(maps.goal[:, None], maps, rules)[:, 0]
    goal = torch.where(maps.has_goal[:, None], maps.goal, goal)
    goal_ok = torch.where(maps.has_goal, fixed_goal_ok, goal_ok)
    return torch.cat([start_xy, heading[:, None]], -1), goal, start_ok & goal_ok
