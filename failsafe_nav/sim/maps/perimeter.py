"""Landmarks along the edges of a random polygon: a feature-rich rim around an open interior."""

from __future__ import annotations

import math
from typing import Annotated

import torch

from failsafe_nav.arguments import at_least, checked, non_negative, positive
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator, random_counts, square_bounds, uniform
from failsafe_nav.sim.maps.polyline import points_at, segment_lengths


class PerimeterMap(MapGenerator):
    """A star-shaped polygon of ``min_vertices``..``max_vertices`` vertices at ``min_radius``..
    ``max_radius`` m from the centre of a ``size`` m square, with a landmark every ``spacing`` m
    (jittered by ``jitter`` m) along its edges. Crossing the interior loses sight of the rim."""

    @checked
    def __init__(
        self,
        size: Annotated[float, positive()] = 30.0,
        min_vertices: Annotated[int, at_least(3)] = 5,
        max_vertices: Annotated[int, at_least(3)] = 8,
        min_radius: Annotated[float, positive()] = 7.0,
        max_radius: Annotated[float, positive()] = 12.0,
        spacing: Annotated[float, positive()] = 3.2,
        jitter: Annotated[float, non_negative()] = 0.3,
        max_landmarks: Annotated[int, at_least(1)] = 40,
    ):
        self.size, self.spacing, self.jitter = size, spacing, jitter
        self.min_vertices, self.max_vertices = min_vertices, max_vertices
        self.min_radius, self.max_radius = min_radius, max_radius
        self.max_landmarks = max_landmarks

    def generate(self, n, generator, device):
        k = self.max_vertices
        num_vertices = random_counts(n, self.min_vertices, self.max_vertices, generator, device)
        sector = 2 * math.pi / num_vertices[:, None]
        slot = torch.arange(k, device=device).expand(n, k)
        angle = (slot + uniform((n, k), 0.15, 0.85, generator, device)) * sector
        angle = angle + uniform((n, 1), 0.0, 2 * math.pi, generator, device)
        radius = uniform((n, k), self.min_radius, self.max_radius, generator, device)
        centre = self.size / 2 + uniform((n, 1, 2), -1.0, 1.0, generator, device)
        vertices = centre + radius[..., None] * torch.stack((angle.cos(), angle.sin()), -1)
        # Rows with fewer vertices repeat their last one: zero-length edges change nothing.
        last = torch.minimum(slot, num_vertices[:, None] - 1)
        vertices = vertices.gather(1, last[..., None].expand(-1, -1, 2))
        closing = vertices.gather(1, torch.zeros(n, 1, 2, dtype=torch.long, device=device))
        ring = torch.cat([vertices, closing], 1)

        perimeter = segment_lengths(ring).sum(1)
        index = torch.arange(self.max_landmarks, device=device)
        arc = (index + 0.5) * self.spacing + uniform(
            (n, self.max_landmarks), -self.jitter, self.jitter, generator, device
        )
        landmarks, _ = points_at(ring, arc)
        mask = arc < perimeter[:, None] - 0.5 * self.spacing
        return MapBatch.without_endpoints(landmarks, mask, square_bounds(n, self.size, device))
