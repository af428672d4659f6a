"""The probability a Gaussian position belief gives to being within a radius of the goal.

P(|x - g| < r) for x ~ N(mu, Sigma) in the plane: a generalised chi-square probability with no
closed form once Sigma is anisotropic or mu != g. Computed by a fixed quadrature, batched and on
the device with no host read, in float64:

1. rotate into the eigenbasis of Sigma (a rotation keeps the goal disc a disc): y ~ N(m, diag(s1^2, s2^2)),
   s1 >= s2, m = V^T (mu - g);
2. integrate over the major axis y1 in [-r, r] with the minor axis in closed form,
   P = int N(y1; m1, s1) [Phi((h - m2) / s2) - Phi((-h - m2) / s2)] dy1, h = sqrt(r^2 - y1^2);
3. substitute y1 = r sin(phi) (removes the square-root ends of the chord at y1 = +-r), keep only
   m1 +- 8 s1 (the rest holds < 1e-15 of the mass), split at m1 and where the chord passes the minor
   axis' mean (h = |m2|, where the inner factor steps when s2 is small), and take Gauss-Legendre
   nodes on each piece.

Accurate to better than 1e-4 against an adaptive quadrature over spreads of 1e-6 to 10 m,
eccentricities to rank one and distances on and around the radius (tests/test_arrival.py); a zero
covariance gives the indicator |mu - g| < r. A covariance that is not positive semi-definite gives
NaN, which no confidence test accepts.
"""

from __future__ import annotations

import math

import numpy as np
import torch

NODES_PER_PIECE = 24  # Gauss-Legendre nodes on each of the 4 pieces: 96 density evaluations per belief
TAIL_STDS = 8.0  # the major axis is integrated over m1 +- 8 s1: the mass outside is below 1e-15
POINT_STD = 1e-9  # m: a belief narrower than this along its major axis is a point (the indicator)
PSD_SLACK = 1e-12  # m^2: a smallest eigenvalue above -PSD_SLACK (rounding) is taken as zero
_NODES, _WEIGHTS = (torch.from_numpy(v) for v in np.polynomial.legendre.leggauss(NODES_PER_PIECE))


def arrival_probability(offset: torch.Tensor, covariance: torch.Tensor, radius: float) -> torch.Tensor:
    """P(|x - g| < ``radius``) (B,) for a position belief x ~ N(g + ``offset``, ``covariance``).

    Args:
        offset: (B, 2) m, the believed position minus the goal.
        covariance: (B, 2, 2) m^2 position covariance, or (B, 3, 3) pose covariance (its position block).
        radius: m, > 0.

    Returns: (B,) in ``offset``'s dtype, in [0, 1]; NaN where ``covariance`` is not positive
    semi-definite (:func:`is_positive_semidefinite`).
    """
    dtype, device = offset.dtype, offset.device
    mu = offset.double()
    a, b, c = (covariance[:, i, j].double() for i, j in ((0, 0), (0, 1), (1, 1)))
    # closed-form eigen-decomposition of the 2x2 block: major variance, minor variance, major axis angle
    mid, half = 0.5 * (a + c), torch.sqrt(0.25 * (a - c).square() + b.square())
    major_std = (mid + half).clamp_min(0).sqrt()
    minor_std = (mid - half).clamp_min(0).sqrt().clamp_min(1e-300)  # 0 makes the inner factor an exact step
    angle = 0.5 * torch.atan2(2 * b, a - c)
    cos, sin = angle.cos(), angle.sin()
    m1 = cos * mu[:, 0] + sin * mu[:, 1]
    m2 = -sin * mu[:, 0] + cos * mu[:, 1]

    s1 = major_std.clamp_min(POINT_STD)
    lo = torch.maximum(m1 - TAIL_STDS * s1, torch.full_like(m1, -radius))
    hi = torch.minimum(m1 + TAIL_STDS * s1, torch.full_like(m1, radius))
    chord_step = (radius**2 - m2.square()).clamp_min(0).sqrt()  # |y1| where the chord's half-length h = |m2|
    breaks = torch.stack([lo, hi, m1, chord_step, -chord_step], -1)
    breaks = torch.minimum(torch.maximum(breaks, lo[:, None]), hi[:, None]).sort(-1).values
    phi = torch.asin((breaks / radius).clamp(-1.0, 1.0))
    start, end = phi[:, :-1, None], phi[:, 1:, None]  # (B, 4, 1)
    nodes, weights = _NODES.to(device), _WEIGHTS.to(device)
    phi = 0.5 * (end + start) + 0.5 * (end - start) * nodes  # (B, 4, N)
    y1, h = radius * phi.sin(), radius * phi.cos()
    m1, s1, m2, s2 = (v[:, None, None] for v in (m1, s1, m2, minor_std))
    density = torch.exp(-0.5 * ((y1 - m1) / s1).square()) / (s1 * math.sqrt(2 * math.pi))
    inner = torch.special.ndtr((h - m2) / s2) - torch.special.ndtr((-h - m2) / s2)
    # dy1 = h dphi; each piece's Gauss-Legendre sum scaled by half its length
    probability = ((weights * density * h * inner).sum(-1) * 0.5 * (end - start)[..., 0]).sum(-1)
    probability = torch.where(hi > lo, probability, 0.0).clamp(0.0, 1.0)
    point = (mu.square().sum(-1) < radius**2).double()
    probability = torch.where(major_std < POINT_STD, point, probability)
    probability = torch.where(is_positive_semidefinite(covariance), probability, torch.nan)
    return probability.to(dtype)


def is_positive_semidefinite(covariance: torch.Tensor) -> torch.Tensor:
    """(B,) bool: the position block of ``covariance`` (B, 2, 2) or (B, 3, 3) is symmetric positive
    semi-definite up to rounding (smallest eigenvalue >= -1e-12 m^2, off-diagonals equal to 1e-9
    relative) and finite."""
    a, b, c = (covariance[:, i, j].double() for i, j in ((0, 0), (0, 1), (1, 1)))
    b_other = covariance[:, 1, 0].double()
    smallest = 0.5 * (a + c) - torch.sqrt(0.25 * (a - c).square() + b.square())
    symmetric = (b - b_other).abs() <= 1e-9 * (a.abs() + c.abs()) + 1e-15
    finite = torch.isfinite(a) & torch.isfinite(b) & torch.isfinite(c)
    return finite & symmetric & (smallest >= -PSD_SLACK)
