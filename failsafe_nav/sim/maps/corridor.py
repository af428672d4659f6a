"""A bent corridor walled by landmarks, start at one end and goal at the other."""

from __future__ import annotations

import math
from typing import Annotated

import torch

from failsafe_nav.arguments import at_least, checked, non_negative, positive
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator, uniform
from failsafe_nav.sim.maps.polyline import distance_to_polyline, points_at, segment_lengths


class CorridorMap(MapGenerator):
    """A corridor of ``segments`` straight pieces (``min_length``..``max_length`` m each, turning
    by ``min_turn``..``max_turn`` rad left or right), ``half_width`` m from centreline to each
    wall, a wall landmark every ``spacing`` m. The straight line from start to goal cuts through
    a wall or out into the open. Bounds: the corridor's bounding box grown by ``margin`` m."""

    @checked
    def __init__(
        self,
        segments: Annotated[int, at_least(1)] = 3,
        min_length: Annotated[float, positive()] = 6.0,
        max_length: Annotated[float, positive()] = 10.0,
        min_turn: Annotated[float, non_negative()] = 0.5,
        max_turn: Annotated[float, non_negative()] = 1.4,
        half_width: Annotated[float, positive()] = 3.0,
        spacing: Annotated[float, positive()] = 2.5,
        margin: Annotated[float, non_negative()] = 5.0,
        max_landmarks: Annotated[int, at_least(2)] = 40,
    ):
        self.segments, self.min_length, self.max_length = segments, min_length, max_length
        self.min_turn, self.max_turn = min_turn, max_turn
        self.half_width, self.spacing, self.margin = half_width, spacing, margin
        self.max_landmarks = max_landmarks

    def generate(self, n, generator, device):
        s = self.segments
        turn = uniform((n, s - 1), self.min_turn, self.max_turn, generator, device)
        turn = turn * torch.where(torch.rand(n, s - 1, generator=generator, device=device) < 0.5, -1.0, 1.0)
        start_heading = uniform((n, 1), -math.pi, math.pi, generator, device)
        heading = torch.cat([start_heading, start_heading + torch.cumsum(turn, 1)], 1)  # (n, s)
        length = uniform((n, s), self.min_length, self.max_length, generator, device)
        direction = torch.stack((heading.cos(), heading.sin()), -1)
        steps = length[..., None] * direction
        centreline = torch.cat([steps.new_zeros(n, 1, 2), torch.cumsum(steps, 1)], 1)

        per_wall = self.max_landmarks // 2
        arc = torch.arange(per_wall, device=device) * self.spacing
        arc = arc.expand(n, per_wall)
        on_line, segment = points_at(centreline, arc)
        normal = direction.gather(1, segment[..., None].expand(-1, -1, 2)).flip(-1) * torch.tensor(
            [-1.0, 1.0], device=device
        )
        walls = torch.cat([on_line + self.half_width * normal, on_line - self.half_width * normal], 1)
        total = segment_lengths(centreline).sum(1, keepdim=True)
        mask = (arc <= total).repeat(1, 2)
        # Near the inside of a bend the offset walls overlap the corridor: drop those landmarks.
        mask &= distance_to_polyline(walls, centreline) > self.half_width - 0.3
        if walls.shape[1] < self.max_landmarks:
            pad = self.max_landmarks - walls.shape[1]
            walls = torch.cat([walls, walls.new_zeros(n, pad, 2)], 1)
            mask = torch.cat([mask, mask.new_zeros(n, pad)], 1)

        start_xy = centreline[:, 0] + 1.0 * direction[:, 0]
        goal = centreline[:, -1] - 1.0 * direction[:, -1]
        inf = float("inf")
        low = torch.minimum(walls.masked_fill(~mask[..., None], inf).amin(1), torch.minimum(start_xy, goal))
        high = torch.maximum(walls.masked_fill(~mask[..., None], -inf).amax(1), torch.maximum(start_xy, goal))
        bounds = torch.cat([low - self.margin, high + self.margin], -1)

        batch = MapBatch.without_endpoints(walls, mask, bounds)
        batch.start = torch.cat([start_xy, heading[:, :1]], -1)
        batch.goal = goal
        batch.has_start = torch.ones(n, dtype=torch.bool, device=device)
        batch.has_goal = torch.ones(n, dtype=torch.bool, device=device)
        return batch
