"""A strait: two shores of landmarks with open water between, and sometimes a chain of landmarks
bowing out to one side that a robot can follow across."""

from __future__ import annotations

from typing import Annotated

import torch

from failsafe_nav.arguments import at_least, checked, non_negative, positive, probability
from failsafe_nav.sim.maps.base import random_counts, uniform
from failsafe_nav.sim.maps.scene import Scene, SceneGenerator, along, shore

RAMP = 3.0  # m along the line over which the chain leaves its shore (keeps the open stretch blind)
CHAIN_END_OFFSET = 3.0  # m beside the endpoint where the chain meets its shore
ROUTE_GAP = 2.5  # m between the chain and the intended route beside it


class StraitMap(SceneGenerator):
    """Start and goal ``open + 2 * sensor_range`` m apart (``open`` in ``min_open``..``max_open``
    m): the straight line sees no landmark over its middle ``open`` m. Each endpoint has a shore
    of ``min_shore_landmarks``..``max_shore_landmarks`` landmarks ``shore_radius``..+1 m behind
    it. With probability ``detour_probability`` a chain of landmarks (one every
    ``min_spacing``..``max_spacing`` m) bows out ``min_detour_offset``..``max_detour_offset`` m to
    one side; a route 2.5 m inside it keeps landmarks in view the whole way. Without the chain no
    route avoids the open water. Bounds: the scene's bounding box grown by ``margin`` m.
    """

    @checked
    def __init__(
        self,
        min_open: Annotated[float, non_negative()] = 2.0,
        max_open: Annotated[float, non_negative()] = 8.0,
        sensor_range: float = 5.0,
        min_shore_landmarks: Annotated[int, at_least(2)] = 3,
        max_shore_landmarks: Annotated[int, at_least(2)] = 5,
        shore_radius: Annotated[float, positive()] = 2.5,
        detour_probability: Annotated[float, probability()] = 0.5,
        min_detour_offset: Annotated[float, positive()] = 6.0,
        max_detour_offset: Annotated[float, positive()] = 9.0,
        min_spacing: Annotated[float, positive()] = 2.0,
        max_spacing: Annotated[float, positive()] = 3.0,
        margin: Annotated[float, non_negative()] = 5.0,
        max_landmarks: Annotated[int, at_least(4)] = 40,
    ):
        if min_detour_offset < sensor_range + 1.0:
            raise ValueError(
                f"min_detour_offset={min_detour_offset} must be at least sensor_range + 1 = {sensor_range + 1}: "
                "the straight line would see the chain"
            )
        self.min_open, self.max_open, self.sensor_range = float(min_open), float(max_open), float(sensor_range)
        self.min_shore, self.max_shore, self.shore_radius = (
            int(min_shore_landmarks),
            int(max_shore_landmarks),
            shore_radius,
        )
        self.detour_probability = float(detour_probability)
        self.min_offset, self.max_offset = float(min_detour_offset), float(max_detour_offset)
        self.min_spacing, self.max_spacing, self.margin = float(min_spacing), float(max_spacing), float(margin)
        self.max_landmarks = int(max_landmarks)
        self.chain_slots = self.max_landmarks - 2 * self.max_shore
        if self.chain_slots * self.min_spacing < self.longest_chain():
            raise ValueError(
                f"max_landmarks={max_landmarks} leaves {self.chain_slots} chain slots, too few for the longest "
                f"chain ({self.longest_chain():.1f} m at {self.min_spacing} m spacing)"
            )

    def longest_chain(self) -> float:
        distance = self.max_open + 2 * self.sensor_range
        ramp = ((RAMP**2) + (self.max_offset - CHAIN_END_OFFSET) ** 2) ** 0.5
        return distance - 2 * RAMP + 2 * ramp

    def scenes(self, n: int, generator: torch.Generator, device) -> Scene:
        open_length = uniform((n,), self.min_open, self.max_open, generator, device)
        distance = open_length + 2 * self.sensor_range
        zero = torch.zeros(n, device=device)
        start_shore, start_mask = shore(
            zero, +1, random_counts(n, self.min_shore, self.max_shore, generator, device), self.max_shore,
            self.shore_radius, generator, device,
        )  # fmt: skip
        goal_shore, goal_mask = shore(
            distance, -1, random_counts(n, self.min_shore, self.max_shore, generator, device), self.max_shore,
            self.shore_radius, generator, device,
        )  # fmt: skip
        side = torch.where(torch.rand(n, generator=generator, device=device) < 0.5, -1.0, 1.0)[:, None]
        offset = uniform((n, 1), self.min_offset, self.max_offset, generator, device)

        def bow(lateral_end: float, lateral_mid: torch.Tensor, ramp: float = RAMP) -> torch.Tensor:
            x = torch.stack([zero, zero + ramp, distance - ramp, distance], 1)
            y = torch.cat([zero[:, None] + lateral_end, lateral_mid, lateral_mid, zero[:, None] + lateral_end], 1)
            return torch.stack([x, side * y], -1)

        spacing = uniform((n, 1), self.min_spacing, self.max_spacing, generator, device)
        chain, chain_mask = along(bow(CHAIN_END_OFFSET, offset), spacing, self.chain_slots)
        has_route = torch.rand(n, generator=generator, device=device) < self.detour_probability
        chain_mask &= has_route[:, None]
        return Scene.canonical(
            torch.cat([start_shore, goal_shore, chain], 1),
            torch.cat([start_mask, goal_mask, chain_mask], 1),
            distance,
            route=bow(0.0, offset - ROUTE_GAP, RAMP + ROUTE_GAP),  # a gentler ramp: clear of the chain's
            has_route=has_route,
            open_length=open_length,
            slots=self.max_landmarks,
        )

    def longest_route(self) -> float:
        """m: the longest intended route (the detour beside the chain) this generator can draw."""
        distance = self.max_open + 2 * self.sensor_range
        ramp = ((RAMP + ROUTE_GAP) ** 2 + (self.max_offset - ROUTE_GAP) ** 2) ** 0.5
        return distance - 2 * (RAMP + ROUTE_GAP) + 2 * ramp
