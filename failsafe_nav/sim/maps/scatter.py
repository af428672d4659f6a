"""Landmarks scattered uniformly: dense and open patches appear by chance."""

from __future__ import annotations

from typing import Annotated

import torch

from failsafe_nav.arguments import at_least, checked, positive
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator, random_counts, square_bounds, uniform


class ScatterMap(MapGenerator):
    """``min_landmarks``..``max_landmarks`` landmarks uniform in a ``size`` x ``size`` m square."""

    @checked
    def __init__(
        self,
        size: Annotated[float, positive()] = 30.0,
        min_landmarks: Annotated[int, at_least(0)] = 35,
        max_landmarks: Annotated[int, at_least(1)] = 50,
    ):
        self.size, self.min_landmarks, self.max_landmarks = size, min_landmarks, max_landmarks

    def generate(self, n, generator, device):
        landmarks = uniform((n, self.max_landmarks, 2), 0.0, self.size, generator, device)
        count = random_counts(n, self.min_landmarks, self.max_landmarks, generator, device)
        mask = torch.arange(self.max_landmarks, device=device) < count[:, None]
        return MapBatch.without_endpoints(landmarks, mask, square_bounds(n, self.size, device))
