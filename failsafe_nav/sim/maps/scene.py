"""Route-choice scenes: start and goal placed by the generator, the straight line between them
blind for a while, and in some scenes a route that keeps landmarks in view.

Each family builds its scene in a canonical frame (start at the origin, goal on the +x axis),
then :func:`place` turns and shifts it to a random pose and bounds it. :class:`Scene` keeps the
intended route (the polyline a localisation-aware robot could follow) for tests and planners.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import torch

from failsafe_nav.arguments import ConfigError, build_from
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator, uniform
from failsafe_nav.sim.maps.polyline import points_at, segment_lengths

SHORE_SPREAD = 0.2  # rad kept clear of the perpendicular, so shore landmarks lie behind the endpoint


@dataclass
class Scene:
    """``n`` scenes: ``landmarks`` (n, L, 2), ``mask`` (n, L), ``start`` (n, 3), ``goal`` (n, 2),
    ``route`` (n, R, 2) the intended landmark-keeping route from start to goal (meaningful where
    ``has_route``), ``has_route`` (n,) bool, ``open_length`` (n,) m of the straight line that is
    guaranteed to see no landmark within the sensor range, world frame (m)."""

    landmarks: torch.Tensor
    mask: torch.Tensor
    start: torch.Tensor
    goal: torch.Tensor
    route: torch.Tensor
    has_route: torch.Tensor
    open_length: torch.Tensor

    @classmethod
    def canonical(
        cls,
        landmarks: torch.Tensor,
        mask: torch.Tensor,
        goal_x: torch.Tensor,
        route: torch.Tensor,
        has_route: torch.Tensor,
        open_length: torch.Tensor,
        slots: int,
    ) -> Scene:
        """A scene in the canonical frame: start at the origin facing +x, goal at (``goal_x``, 0);
        landmark slots padded to ``slots``."""
        n, zero = landmarks.shape[0], torch.zeros_like(goal_x)
        pad = slots - landmarks.shape[1]
        return cls(
            landmarks=torch.cat([landmarks, landmarks.new_zeros(n, pad, 2)], 1),
            mask=torch.cat([mask, mask.new_zeros(n, pad)], 1),
            start=torch.stack([zero, zero, zero], -1),
            goal=torch.stack([goal_x, zero], -1),
            route=route,
            has_route=has_route,
            open_length=open_length,
        )

    def to_batch(self, margin: float) -> MapBatch:
        """The scenes as a map batch with fixed endpoints; bounds: the landmarks' and endpoints'
        bounding box grown by ``margin`` m."""
        n, device = self.landmarks.shape[0], self.landmarks.device
        inf = float("inf")
        points = torch.cat([self.start[:, None, :2], self.goal[:, None]], 1)
        low = torch.minimum(self.landmarks.masked_fill(~self.mask[..., None], inf).amin(1), points.amin(1))
        high = torch.maximum(self.landmarks.masked_fill(~self.mask[..., None], -inf).amax(1), points.amax(1))
        batch = MapBatch.without_endpoints(self.landmarks, self.mask, torch.cat([low - margin, high + margin], -1))
        batch.start, batch.goal = self.start, self.goal
        batch.has_start = torch.ones(n, dtype=torch.bool, device=device)
        batch.has_goal = torch.ones(n, dtype=torch.bool, device=device)
        return batch


def shore(
    centre_x: torch.Tensor, facing: float, count: torch.Tensor, slots: int, radius: float, generator, device
) -> tuple[torch.Tensor, torch.Tensor]:
    """Up to ``slots`` landmarks (n, slots, 2) and mask on a half ring of ``radius``..``radius + 1``
    m behind the point (``centre_x``, 0) (n,), opening towards ``facing`` (+1: +x, -1: -x);
    ``count`` (n,) of them are real. Behind the endpoint, they never see the open stretch."""
    n = centre_x.shape[0]
    half = math.pi / 2 - SHORE_SPREAD
    angle = uniform((n, slots), -half, half, generator, device) + (math.pi if facing > 0 else 0.0)
    r = uniform((n, slots), radius, radius + 1.0, generator, device)
    points = torch.stack([centre_x[:, None] + r * angle.cos(), r * angle.sin()], -1)
    mask = torch.arange(slots, device=device) < count[:, None]
    return points, mask


def place(scene: Scene, generator: torch.Generator) -> Scene:
    """``scene`` turned by a random angle about its start and shifted by up to 10 m; the start
    heading drawn uniformly (the robot must turn towards its route)."""
    n, device = scene.start.shape[0], scene.start.device
    angle = uniform((n,), -math.pi, math.pi, generator, device)
    c, s = angle.cos(), angle.sin()
    rotation = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)  # (n, 2, 2)
    shift = uniform((n, 1, 2), -10.0, 10.0, generator, device)

    def move(points: torch.Tensor) -> torch.Tensor:
        return points @ rotation.transpose(1, 2) + shift

    heading = uniform((n, 1), -math.pi, math.pi, generator, device)
    start = torch.cat([move(scene.start[:, None, :2])[:, 0], heading], -1)
    return Scene(
        landmarks=move(scene.landmarks).masked_fill(~scene.mask[..., None], 0.0),
        mask=scene.mask,
        start=start,
        goal=move(scene.goal[:, None])[:, 0],
        route=move(scene.route),
        has_route=scene.has_route,
        open_length=scene.open_length,
    )


def along(vertices: torch.Tensor, spacing: torch.Tensor, slots: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Points every ``spacing`` (n, 1) m along polylines ``vertices`` (n, V, 2), up to ``slots``
    of them, and the mask of those within the polyline's length."""
    arc = torch.arange(slots, device=vertices.device) * spacing
    points, _ = points_at(vertices, arc)
    return points, arc <= segment_lengths(vertices).sum(1, keepdim=True)


class SceneGenerator(MapGenerator):
    """A map generator that builds route-choice scenes: :meth:`scenes` in the canonical frame,
    turned and shifted at random by :meth:`generate`, bounded ``margin`` m beyond the scene."""

    margin: float

    @abc.abstractmethod
    def scenes(self, n: int, generator: torch.Generator, device) -> Scene:
        """``n`` scenes in the canonical frame (start at the origin, goal on the +x axis)."""

    @abc.abstractmethod
    def longest_route(self) -> float:
        """m: the longest intended route this generator can draw (checked against ``env.max_steps``)."""

    def generate(self, n, generator, device):
        return place(self.scenes(n, generator, device), generator).to_batch(self.margin)

    @classmethod
    def check_option(cls, node, cfg, key: str) -> None:
        """The generator builds, and its longest intended route fits the episode:
        ``env.max_steps * env.dt * max(v)`` m."""
        budget = cfg.env.max_steps * cfg.env.dt * max(cfg.env.linear_velocities)
        try:
            generator = build_from(node)
        except Exception as err:  # noqa: BLE001  (the generator's ValueError, or a bad _target_)
            raise ConfigError(f"{key}.{err.__cause__ or err}".splitlines()[0]) from None
        route = generator.longest_route()
        if route > budget:
            raise ConfigError(
                f"{key}: its longest intended route is {route:.1f} m, more than env.max_steps={cfg.env.max_steps} "
                f"x env.dt={cfg.env.dt} s x {max(cfg.env.linear_velocities)} m/s = {budget:.1f} m: "
                f"raise env.max_steps or shorten the scenes ({key}.max_open and the offsets or depths)"
            )
