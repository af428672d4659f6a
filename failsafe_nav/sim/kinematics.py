"""Unicycle kinematics, batched over any leading dimensions."""

from __future__ import annotations

import math

import torch


def wrap_angle(angle: torch.Tensor) -> torch.Tensor:
    """Wrap angles (rad) to [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def unicycle_step(pose: torch.Tensor, v: torch.Tensor, w: torch.Tensor, dt: float) -> torch.Tensor:
    """Integrate a unicycle exactly over ``dt`` seconds at constant ``v`` (m/s) and ``w`` (rad/s).

    ``pose`` is ``(..., 3)`` with x, y (m) and heading (rad); ``v`` and ``w`` are ``(...)``.
    The robot moves along a circular arc; the chord formula
    ``chord = v dt sinc(w dt / 2)`` in the direction ``heading + w dt / 2`` is exact and has no
    special case for ``w = 0``.
    """
    turn = w * dt
    mid_heading = pose[..., 2] + 0.5 * turn
    # torch.sinc is the normalised sinc: sin(pi x) / (pi x)
    chord = v * dt * torch.sinc(turn / (2 * math.pi))
    x = pose[..., 0] + chord * torch.cos(mid_heading)
    y = pose[..., 1] + chord * torch.sin(mid_heading)
    heading = wrap_angle(pose[..., 2] + turn)
    return torch.stack((x, y, heading), dim=-1)
