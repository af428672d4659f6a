"""Islands: small clusters of landmarks off to one side of an open crossing, stepping stones
that a robot can hop along, unless one is missing."""

from __future__ import annotations

import math
from typing import Annotated

import torch

from failsafe_nav.arguments import at_least, checked, non_negative, positive, probability
from failsafe_nav.sim.maps.base import random_counts, uniform
from failsafe_nav.sim.maps.scene import Scene, SceneGenerator, shore

ISLAND_SIZE = 3  # landmarks per island
ISLAND_RADIUS = 1.2  # m from an island's centre to its landmarks
ROUTE_GAP = 3.0  # m from an island's centre to the intended route beside it
EDGE = 2.5  # m along the line before the first and after the last island


class IslandsMap(SceneGenerator):
    """Start and goal ``open + 2 * sensor_range`` m apart (the straight line blind over its middle
    ``open`` m, ``min_open``..``max_open``), shores of ``min_shore_landmarks``..
    ``max_shore_landmarks`` behind each endpoint, and islands of three landmarks one every
    ``hop`` m (``min_hop``..``max_hop``) along the crossing, each ``min_offset``..``max_offset``
    m to the same side. With probability ``gap_probability`` one island is missing and the hop
    across its place is blind: no route keeps landmarks in view. Kept out of the training mix by
    default: the held-out family of the route-choice study.
    """

    @checked
    def __init__(
        self,
        min_open: Annotated[float, non_negative()] = 2.0,
        max_open: Annotated[float, non_negative()] = 8.0,
        sensor_range: float = 5.0,
        min_shore_landmarks: Annotated[int, at_least(2)] = 3,
        max_shore_landmarks: Annotated[int, at_least(2)] = 4,
        min_hop: Annotated[float, positive()] = 3.5,
        max_hop: Annotated[float, positive()] = 5.0,
        min_offset: Annotated[float, positive()] = 6.5,
        max_offset: Annotated[float, positive()] = 8.0,
        gap_probability: Annotated[float, probability()] = 0.4,
        margin: Annotated[float, non_negative()] = 5.0,
        max_landmarks: Annotated[int, at_least(4)] = 40,
    ):
        if min_offset < sensor_range + ISLAND_RADIUS + 0.2:
            raise ValueError(
                f"min_offset={min_offset} must be at least sensor_range + {ISLAND_RADIUS + 0.2} = "
                f"{sensor_range + ISLAND_RADIUS + 0.2}: the straight line would see the islands"
            )
        self.min_open, self.max_open, self.sensor_range = float(min_open), float(max_open), float(sensor_range)
        self.min_shore, self.max_shore = int(min_shore_landmarks), int(max_shore_landmarks)
        self.min_hop, self.max_hop = float(min_hop), float(max_hop)
        self.min_offset, self.max_offset = float(min_offset), float(max_offset)
        self.gap_probability, self.margin, self.max_landmarks = float(gap_probability), float(margin), max_landmarks
        self.max_islands = math.floor((self.max_open + 2 * sensor_range - 2 * EDGE) / self.min_hop) + 1
        if 2 * self.max_shore + ISLAND_SIZE * self.max_islands > self.max_landmarks:
            raise ValueError(
                f"max_landmarks={max_landmarks} is too few for {self.max_islands} islands of {ISLAND_SIZE} "
                f"and two shores of {self.max_shore}"
            )

    def scenes(self, n: int, generator: torch.Generator, device) -> Scene:
        open_length = uniform((n,), self.min_open, self.max_open, generator, device)
        distance = open_length + 2 * self.sensor_range
        zero = torch.zeros(n, device=device)
        counts = (random_counts(n, self.min_shore, self.max_shore, generator, device) for _ in range(2))
        start_shore, start_mask = shore(zero, +1, next(counts), self.max_shore, 2.5, generator, device)
        goal_shore, goal_mask = shore(distance, -1, next(counts), self.max_shore, 2.5, generator, device)

        k = self.max_islands
        span = distance - 2 * EDGE
        hop = uniform((n,), self.min_hop, self.max_hop, generator, device)
        islands = (span / hop).floor().long() + 1  # (n,) islands that fit at this hop
        hop = span / (islands - 1).clamp_min(1)  # spread them evenly over the span
        index = torch.arange(k, device=device)
        real = index < islands[:, None]
        side = torch.where(torch.rand(n, generator=generator, device=device) < 0.5, -1.0, 1.0)[:, None]
        centre_x = EDGE + index * hop[:, None]
        centre_y = side * uniform((n, k), self.min_offset, self.max_offset, generator, device)
        has_route = torch.rand(n, generator=generator, device=device) >= self.gap_probability
        inner = (islands - 2).clamp_min(1)  # islands other than the first and the last
        missing = 1 + (torch.rand(n, generator=generator, device=device) * inner).floor().long()
        real &= has_route[:, None] | (index != missing[:, None])

        turn = uniform((n, k, 1), 0.0, 2 * math.pi, generator, device)
        corners = turn + torch.arange(ISLAND_SIZE, device=device) * (2 * math.pi / ISLAND_SIZE)
        rocks = torch.stack(
            [centre_x[..., None] + ISLAND_RADIUS * corners.cos(), centre_y[..., None] + ISLAND_RADIUS * corners.sin()],
            -1,
        ).reshape(n, k * ISLAND_SIZE, 2)
        rock_mask = real[..., None].expand(n, k, ISLAND_SIZE).reshape(n, k * ISLAND_SIZE)

        # the route passes each island on the line's side; islands past the last real one repeat the goal
        inner_y = centre_y - side * ROUTE_GAP
        last = (islands - 1)[:, None]
        waypoint_x = torch.where(index <= last, centre_x, distance[:, None])
        waypoint_y = torch.where(index <= last, inner_y, zero[:, None])
        route = torch.cat(
            [torch.zeros(n, 1, 2, device=device), torch.stack([waypoint_x, waypoint_y], -1),
             torch.stack([distance, zero], -1)[:, None]], 1,
        )  # fmt: skip
        landmarks = torch.cat([start_shore, goal_shore, rocks], 1)
        mask = torch.cat([start_mask, goal_mask, rock_mask], 1)
        return Scene.canonical(landmarks, mask, distance, route, has_route, open_length, slots=self.max_landmarks)

    def longest_route(self) -> float:
        """m: the longest intended route: out to the first island, along the islands, back to the goal."""
        distance = self.max_open + 2 * self.sensor_range
        out = (EDGE**2 + (self.max_offset - ROUTE_GAP) ** 2) ** 0.5
        along_islands = (distance - 2 * EDGE) + 2 * (self.max_offset - self.min_offset)
        return 2 * out + along_islands
