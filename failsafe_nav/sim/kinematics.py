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


def euler_step(pose: torch.Tensor, v: torch.Tensor, w: torch.Tensor, dt: float) -> torch.Tensor:
    """One forward-Euler step of the unicycle: straight ``v dt`` along the current heading, then
    turn by ``w dt``. Not the filters' model (they assume the exact arc of :func:`unicycle_step`):
    the world of ``world=euler`` and ``world=mismatch``. Shapes as :func:`unicycle_step`."""
    x = pose[..., 0] + v * dt * torch.cos(pose[..., 2])
    y = pose[..., 1] + v * dt * torch.sin(pose[..., 2])
    heading = wrap_angle(pose[..., 2] + w * dt)
    return torch.stack((x, y, heading), dim=-1)


INTEGRATORS = {"exact": unicycle_step, "euler": euler_step}


def _sinc_and_slope(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """sin(u) / u and its derivative (u cos u - sin u) / u^2, with the series near u = 0."""
    small = u.abs() < 1e-3
    safe = torch.where(small, torch.ones_like(u), u)
    sinc = torch.where(small, 1 - u * u / 6, torch.sin(safe) / safe)
    slope = torch.where(small, -u / 3, (safe * torch.cos(safe) - torch.sin(safe)) / (safe * safe))
    return sinc, slope


def control_jacobian_entries(pose: torch.Tensor, v: torch.Tensor, w: torch.Tensor, dt: float):
    """The position rows of d pose' / d (v, w) of :func:`unicycle_step` as four tensors (...):
    (dx/dv, dx/dw, dy/dv, dy/dw); the heading row is always (0, dt). Also the chord (m) and the
    cos and sin of the mid-step heading, which the pose Jacobian reuses."""
    half_turn = 0.5 * w * dt
    mid_heading = pose[..., 2] + half_turn
    sinc, slope = _sinc_and_slope(half_turn)
    chord = v * dt * sinc
    cos, sin = torch.cos(mid_heading), torch.sin(mid_heading)
    dchord_dv = dt * sinc
    dchord_dw = v * dt * slope * 0.5 * dt
    entries = (
        dchord_dv * cos,
        dchord_dw * cos - chord * sin * 0.5 * dt,
        dchord_dv * sin,
        dchord_dw * sin + chord * cos * 0.5 * dt,
    )
    return entries, chord, cos, sin


def unicycle_jacobians(
    pose: torch.Tensor, v: torch.Tensor, w: torch.Tensor, dt: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Jacobians of :func:`unicycle_step` at ``pose`` (..., 3), ``v`` (m/s), ``w`` (rad/s) (...):
    ``G`` (..., 3, 3) with respect to the pose and ``V`` (..., 3, 2) with respect to (v, w)."""
    (v11, v12, v21, v22), chord, cos, sin = control_jacobian_entries(pose, v, w, dt)
    zero, one = torch.zeros_like(chord), torch.ones_like(chord)
    G = torch.stack(
        [
            torch.stack([one, zero, -chord * sin], -1),
            torch.stack([zero, one, chord * cos], -1),
            torch.stack([zero, zero, one], -1),
        ],
        -2,
    )
    V = torch.stack([torch.stack([v11, v12], -1), torch.stack([v21, v22], -1), torch.stack([zero, zero + dt], -1)], -2)
    return G, V
