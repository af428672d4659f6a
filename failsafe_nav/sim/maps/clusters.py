"""Gaussian blobs of landmarks strung along a random chain, with open gaps between them."""

from __future__ import annotations

import math
from typing import Annotated

import torch

from failsafe_nav.arguments import at_least, checked, non_negative, positive
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator, random_counts, square_bounds, uniform


class ClustersMap(MapGenerator):
    """Blobs of landmarks in a ``size`` x ``size`` m square.

    Cluster centres follow a random chain with ``min_gap``..``max_gap`` m between neighbours, so
    the gaps are open but crossable near the chain; a straight line between two blobs off the
    chain crosses open space. Each landmark belongs to a random cluster with a Gaussian offset
    of ``cluster_std`` m.
    """

    @checked
    def __init__(
        self,
        size: Annotated[float, positive()] = 30.0,
        min_clusters: Annotated[int, at_least(1)] = 3,
        max_clusters: Annotated[int, at_least(2)] = 6,
        cluster_std: Annotated[float, positive()] = 3.0,
        min_gap: Annotated[float, non_negative()] = 6.0,
        max_gap: Annotated[float, non_negative()] = 9.0,
        min_landmarks: Annotated[int, at_least(0)] = 15,
        max_landmarks: Annotated[int, at_least(1)] = 30,
    ):
        self.size, self.cluster_std = size, cluster_std
        self.min_clusters, self.max_clusters = min_clusters, max_clusters
        self.min_gap, self.max_gap = min_gap, max_gap
        self.min_landmarks, self.max_landmarks = min_landmarks, max_landmarks

    def generate(self, n, generator, device):
        k = self.max_clusters
        margin = 2.0 * self.cluster_std
        first = uniform((n, 1, 2), margin, self.size - margin, generator, device)
        turns = uniform((n, k - 1), -math.pi / 2, math.pi / 2, generator, device)
        heading = uniform((n, 1), -math.pi, math.pi, generator, device) + torch.cumsum(turns, 1)
        gap = uniform((n, k - 1), self.min_gap, self.max_gap, generator, device)
        steps = gap[..., None] * torch.stack((heading.cos(), heading.sin()), -1)
        centres = torch.cat([first, first + torch.cumsum(steps, 1)], 1)
        # Reflect off the walls so chains stay inside the square without piling up on an edge.
        centres = _reflect(centres, margin, self.size - margin)

        num_clusters = random_counts(n, self.min_clusters, self.max_clusters, generator, device)
        owner = (torch.rand(n, self.max_landmarks, generator=generator, device=device) * num_clusters[:, None]).long()
        owner = owner.clamp_max(k - 1)
        offsets = self.cluster_std * torch.randn(n, self.max_landmarks, 2, generator=generator, device=device)
        landmarks = centres.gather(1, owner[..., None].expand(-1, -1, 2)) + offsets
        count = random_counts(n, self.min_landmarks, self.max_landmarks, generator, device)
        mask = torch.arange(self.max_landmarks, device=device) < count[:, None]
        return MapBatch.without_endpoints(landmarks, mask, square_bounds(n, self.size, device))


def _reflect(x: torch.Tensor, low: float, high: float) -> torch.Tensor:
    span = high - low
    folded = torch.remainder(x - low, 2 * span)
    return low + torch.where(folded > span, 2 * span - folded, folded)
