"""An inlet: start and goal at the two corners of its mouth, walls of landmarks along its sides
and, in some scenes, across its head."""

from __future__ import annotations

from typing import Annotated

import torch

from failsafe_nav.arguments import at_least, checked, non_negative, positive, probability
from failsafe_nav.sim.maps.base import uniform
from failsafe_nav.sim.maps.scene import Scene, SceneGenerator, along

WALL_SETBACK = 2.5  # m from an endpoint to the side wall beside it (>= the endpoint clearance)
MOUTH_OVERHANG = 3.0  # m the side walls reach past the mouth line (the goal sees two of them)
ROUTE_GAP = 2.5  # m between a wall and the intended route beside it


class InletMap(SceneGenerator):
    """Start and goal ``open + 2 * (sensor_range - 2.5 + jitter)`` m apart on the mouth of an inlet
    (``open`` in ``min_open``..``max_open`` m: the straight line along the mouth sees nothing over
    its middle ``open`` m),
    side walls ``min_depth``..``max_depth`` m deep, a landmark every ``min_spacing``..
    ``max_spacing`` m jittered by ``jitter`` m. With probability ``head_probability`` a wall
    closes the head of the inlet and a route 2.5 m inside the walls keeps them in view; without
    it the walls are two jetties and every crossing is blind. A generalised ``bay`` (which stays
    an evaluation map). Bounds: the scene's bounding box grown by ``margin`` m.
    """

    @checked
    def __init__(
        self,
        min_open: Annotated[float, non_negative()] = 2.0,
        max_open: Annotated[float, non_negative()] = 8.0,
        sensor_range: float = 5.0,
        min_depth: Annotated[float, positive()] = 8.0,
        max_depth: Annotated[float, positive()] = 12.0,
        min_spacing: Annotated[float, positive()] = 2.0,
        max_spacing: Annotated[float, positive()] = 3.0,
        jitter: Annotated[float, non_negative()] = 0.3,
        head_probability: Annotated[float, probability()] = 0.5,
        margin: Annotated[float, non_negative()] = 5.0,
        max_landmarks: Annotated[int, at_least(4)] = 40,
    ):
        if min_depth < sensor_range + 2.0:
            raise ValueError(
                f"min_depth={min_depth} must be at least sensor_range + 2 = {sensor_range + 2}: "
                "the straight line along the mouth would see the head wall"
            )
        self.min_open, self.max_open, self.sensor_range = float(min_open), float(max_open), float(sensor_range)
        self.min_depth, self.max_depth = float(min_depth), float(max_depth)
        self.min_spacing, self.max_spacing, self.jitter = float(min_spacing), float(max_spacing), float(jitter)
        self.head_probability, self.margin, self.max_landmarks = float(head_probability), float(margin), max_landmarks
        longest_wall = 2 * (self.max_depth + MOUTH_OVERHANG + sensor_range + jitter) + self.max_open
        if self.max_landmarks * self.min_spacing < longest_wall:
            raise ValueError(
                f"max_landmarks={max_landmarks} is too few for the longest wall ({longest_wall:.1f} m at "
                f"{self.min_spacing} m spacing)"
            )

    def mouth_width(self, open_length: torch.Tensor) -> torch.Tensor:
        """m between start and goal: the straight line is blind where both side walls are beyond range."""
        return open_length + 2 * (self.sensor_range - WALL_SETBACK + self.jitter)

    def scenes(self, n: int, generator: torch.Generator, device) -> Scene:
        open_length = uniform((n,), self.min_open, self.max_open, generator, device)
        width = self.mouth_width(open_length)
        depth = uniform((n,), self.min_depth, self.max_depth, generator, device)
        zero = torch.zeros(n, device=device)
        left, right = zero - WALL_SETBACK, width + WALL_SETBACK
        bottom = zero - MOUTH_OVERHANG
        # one wall as a polyline: up the left side, across the head, down the right side
        wall = torch.stack(
            [torch.stack([left, bottom], -1), torch.stack([left, depth], -1),
             torch.stack([right, depth], -1), torch.stack([right, bottom], -1)], 1,
        )  # fmt: skip
        spacing = uniform((n, 1), self.min_spacing, self.max_spacing, generator, device)
        landmarks, mask = along(wall, spacing, self.max_landmarks)
        landmarks = landmarks + uniform(landmarks.shape, -self.jitter, self.jitter, generator, device)
        has_route = torch.rand(n, generator=generator, device=device) < self.head_probability
        # without a head the walls are jetties: drop the landmarks across the head (beyond range of both sides)
        on_head = (landmarks[..., 1] > depth[:, None] - 0.5) & (landmarks[..., 0] > left[:, None] + self.sensor_range)
        on_head &= landmarks[..., 0] < right[:, None] - self.sensor_range
        mask &= has_route[:, None] | ~on_head
        inner_top = depth - ROUTE_GAP
        route = torch.stack(
            [torch.stack([zero, zero], -1), torch.stack([left + ROUTE_GAP, inner_top], -1),
             torch.stack([right - ROUTE_GAP, inner_top], -1), torch.stack([width, zero], -1)], 1,
        )  # fmt: skip
        return Scene.canonical(landmarks, mask, width, route, has_route, open_length, slots=self.max_landmarks)

    def longest_route(self) -> float:
        """m: the longest intended route (up one wall, across the head, down the other)."""
        width = self.max_open + 2 * (self.sensor_range - WALL_SETBACK + self.jitter)
        side = ((self.max_depth - ROUTE_GAP) ** 2 + (WALL_SETBACK - ROUTE_GAP) ** 2) ** 0.5
        return 2 * side + width + 2 * (ROUTE_GAP - WALL_SETBACK)
