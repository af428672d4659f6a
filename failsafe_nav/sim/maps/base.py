"""Map batches and the map-generator interface."""

from __future__ import annotations

import abc
from dataclasses import dataclass, fields

import torch


@dataclass
class MapBatch:
    """Maps for ``n`` envs, landmark slots padded to a common ``L``.

    Attributes:
        landmarks: (n, L, 2) landmark centres, world frame (m); padding slots hold 0.
        mask: (n, L) bool, True for real landmarks.
        bounds: (n, 4) world bounds ``xmin, ymin, xmax, ymax`` (m); leaving them is a collision.
        start: (n, 3) start pose (m, m, rad), used where ``has_start``.
        goal: (n, 2) goal position (m), used where ``has_goal``.
        has_start, has_goal: (n,) bool, rows whose generator fixes the start / goal.
    """

    landmarks: torch.Tensor
    mask: torch.Tensor
    bounds: torch.Tensor
    start: torch.Tensor
    goal: torch.Tensor
    has_start: torch.Tensor
    has_goal: torch.Tensor

    @classmethod
    def without_endpoints(cls, landmarks: torch.Tensor, mask: torch.Tensor, bounds: torch.Tensor) -> MapBatch:
        n, device = landmarks.shape[0], landmarks.device
        no = torch.zeros(n, dtype=torch.bool, device=device)
        return cls(
            landmarks=landmarks.masked_fill(~mask[..., None], 0.0),
            mask=mask,
            bounds=bounds,
            start=torch.zeros(n, 3, device=device),
            goal=torch.zeros(n, 2, device=device),
            has_start=no,
            has_goal=no.clone(),
        )

    @property
    def num_slots(self) -> int:
        return self.landmarks.shape[1]

    def pad_to(self, num_slots: int) -> MapBatch:
        """Pad (never truncate) the landmark slots to ``num_slots``."""
        extra = num_slots - self.num_slots
        if extra < 0:
            raise ValueError(f"cannot pad {self.num_slots} landmark slots down to {num_slots}")
        if extra == 0:
            return self
        n = self.landmarks.shape[0]
        return MapBatch(
            landmarks=torch.cat([self.landmarks, self.landmarks.new_zeros(n, extra, 2)], 1),
            mask=torch.cat([self.mask, self.mask.new_zeros(n, extra)], 1),
            bounds=self.bounds,
            start=self.start,
            goal=self.goal,
            has_start=self.has_start,
            has_goal=self.has_goal,
        )

    @staticmethod
    def scatter(n: int, rows: list[torch.Tensor], parts: list[MapBatch]) -> MapBatch:
        """One batch of ``n`` rows where ``parts[k]`` fills ``rows[k]``; all parts share a slot count."""
        merged = {}
        for f in fields(MapBatch):
            first = getattr(parts[0], f.name)
            out = first.new_zeros((n, *first.shape[1:]))
            for index, part in zip(rows, parts):
                out[index] = getattr(part, f.name)
            merged[f.name] = out
        return MapBatch(**merged)


FIELD_MARGIN = 5.0  # m


def square_bounds(n: int, size: float, device: torch.device) -> torch.Tensor:
    """Bounds of a ``size`` m square landmark field grown by :data:`FIELD_MARGIN` on every side.

    The robot cannot sense the bounds, so they lie where no landmark is in sight anyway, like
    the default bounds of a map file (grown by the sensor range)."""
    low, high = -FIELD_MARGIN, size + FIELD_MARGIN
    return torch.tensor([low, low, high, high], device=device).expand(n, 4).clone()


def uniform(shape: tuple[int, ...], low, high, generator: torch.Generator, device) -> torch.Tensor:
    """Uniform samples in [low, high); ``low``/``high`` may be floats or broadcastable tensors."""
    return low + (high - low) * torch.rand(shape, generator=generator, device=device)


def random_counts(n: int, low: int, high: int, generator: torch.Generator, device) -> torch.Tensor:
    """Integer counts in [low, high] per row."""
    return torch.randint(low, high + 1, (n,), generator=generator, device=device)


class MapGenerator(abc.ABC):
    """Gives every env row its own map at each reset.

    A new generator is a subclass here (one module) plus one YAML file in ``conf/map``.
    ``max_landmarks`` is the number of landmark slots every batch it returns has.
    """

    max_landmarks: int

    @abc.abstractmethod
    def generate(self, n: int, generator: torch.Generator, device: torch.device) -> MapBatch:
        """Return ``n`` maps with exactly ``self.max_landmarks`` slots."""

    @classmethod  # noqa: B027  (optional hook: most generators have no such rule)
    def check_option(cls, node, cfg, key: str) -> None:
        """Rules of this option's config ``node`` (at ``key``) that span groups; raise
        :class:`~failsafe_nav.arguments.ConfigError` naming the key. Called at start-up."""
