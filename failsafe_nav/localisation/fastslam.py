"""FastSLAM 1.0 as pure, batched functions: one textbook step per function.

Shapes: poses (..., 3); landmark means (..., 2); 2x2 symmetric covariances stored as their
three entries ``(a, b, c)`` for ``[[a, b], [b, c]]`` in a trailing dim of 3. All 2x2 algebra is
written out in closed form: batched ``torch.linalg`` over millions of tiny matrices is an order of
magnitude slower on a CPU. Names follow Thrun, Burgard and Fox, *Probabilistic Robotics*, ch. 13.
"""

from __future__ import annotations

import math

import torch

from failsafe_nav.localisation.range_bearing import (  # the measurement model both SLAM filters share
    MIN_RANGE,
    gaussian_log_likelihood,
    innovation_covariance,
    predict_measurement,
)
from failsafe_nav.sim.kinematics import unicycle_step, wrap_angle

COVARIANCE_FLOOR = 1e-6  # m^2 added to new landmark covariances so they stay invertible


def sample_motion(
    poses: torch.Tensor, odometry: torch.Tensor, noise: torch.Tensor, v_std: float, w_std: float, dt: float
) -> torch.Tensor:
    """Move every particle ``poses`` (B, P, 3) by the commanded ``odometry`` (B, 2) plus its own
    standard-normal ``noise`` (B, P, 2) scaled by ``v_std`` (m/s) and ``w_std`` (rad/s)."""
    v = odometry[:, None, 0] + v_std * noise[..., 0]
    w = odometry[:, None, 1] + w_std * noise[..., 1]
    return unicycle_step(poses, v, w, dt)


def ekf_update(means: torch.Tensor, cov: torch.Tensor, innovation, S, P):
    """EKF correction of landmark ``means`` (..., 2) and ``cov`` (..., 3): ``K = Sigma H^T S^-1``,
    ``mu += K nu``, ``Sigma -= K H Sigma`` (symmetrised). Returns the five updated entries
    (x, y, a, b, c) as separate tensors."""
    s11, s12, s22 = S
    p11, p12, p21, p22 = P
    det = s11 * s22 - s12 * s12
    # Sigma H^T = P^T, so K = P^T S^-1
    k11 = (p11 * s22 - p21 * s12) / det
    k12 = (p21 * s11 - p11 * s12) / det
    k21 = (p12 * s22 - p22 * s12) / det
    k22 = (p22 * s11 - p12 * s12) / det
    n1, n2 = innovation
    a, b, c = cov.unbind(-1)
    return (
        means[..., 0] + k11 * n1 + k12 * n2,
        means[..., 1] + k21 * n1 + k22 * n2,
        a - (k11 * p11 + k12 * p21),
        b - 0.5 * ((k11 * p12 + k12 * p22) + (k21 * p11 + k22 * p21)),
        c - (k21 * p12 + k22 * p22),
    )


def initialise_landmark(
    poses: torch.Tensor, ranges: torch.Tensor, bearing: torch.Tensor, range_var: float, bearing_var: float
):
    """Inverse measurement model: mean and covariance ``H^-1 R H^-T`` of a landmark first seen at
    ``ranges`` (m), ``bearing`` (rad) from ``poses`` (..., 3), as the five entries (x, y, a, b, c)."""
    angle = poses[..., 2] + bearing
    cos, sin = torch.cos(angle), torch.sin(angle)
    r2 = ranges.clamp_min(MIN_RANGE) ** 2
    return (
        poses[..., 0] + ranges * cos,
        poses[..., 1] + ranges * sin,
        cos * cos * range_var + r2 * sin * sin * bearing_var + COVARIANCE_FLOOR,
        cos * sin * (range_var - r2 * bearing_var),
        sin * sin * range_var + r2 * cos * cos * bearing_var + COVARIANCE_FLOOR,
    )


def landmark_update(poses, stored, z_range, z_bearing, valid, range_var: float, bearing_var: float):
    """One EKF step for every (observation, particle) pair: ``stored`` (N, P, 5) landmark entries
    (x, y, a, b, c) at the targeted map slots, ``poses`` (N, P, 3), measurement ``z_range``,
    ``z_bearing`` (N, 1), ``valid`` (N, P). Known landmarks get the EKF correction, unknown ones the
    inverse-measurement initialisation. Returns the new entries (N, P, 5), the log-likelihood
    gain (N, P) of known landmarks, and the mask of landmarks initialised now (N, P)."""
    means, cov = stored[..., :2], stored[..., 2:]
    seen = cov[..., 0] > 0
    r_hat, b_hat, H = predict_measurement(poses, means)
    S, P = innovation_covariance(H, cov, range_var, bearing_var)
    innovation = (z_range - r_hat, wrap_angle(z_bearing - b_hat))
    updated = ekf_update(means, cov, innovation, S, P)
    loglik = gaussian_log_likelihood(innovation, S)
    fresh = initialise_landmark(poses, z_range, z_bearing, range_var, bearing_var)
    known = valid & seen
    new = valid & ~seen
    # entry by entry on contiguous (N, P) tensors, then one stack into the packed layout
    merged = [torch.where(new, f, torch.where(known, u, o)) for f, u, o in zip(fresh, updated, stored.unbind(-1))]
    return torch.stack(merged, -1), torch.where(known, loglik, torch.zeros_like(loglik)), new


def normalise_log_weights(log_weights: torch.Tensor) -> torch.Tensor:
    """Shift (B, P) log weights so that they sum to one; all -inf rows become uniform."""
    total = torch.logsumexp(log_weights, dim=-1, keepdim=True)
    uniform = torch.full_like(log_weights, -math.log(log_weights.shape[-1]))
    return torch.where(torch.isfinite(total), log_weights - total, uniform)


def effective_sample_size(log_weights: torch.Tensor) -> torch.Tensor:
    """``1 / sum w_i^2`` of normalised (B, P) log weights, (B,)."""
    return torch.exp(-torch.logsumexp(2 * log_weights, dim=-1))


def resampling_positions(kind: str, uniforms: torch.Tensor) -> torch.Tensor:
    """Points in [0, 1) where the weight CDF is inverted, from ``uniforms`` (B, P) in [0, 1).

    systematic: one offset per env (column 0) and even spacing; stratified: one draw per stratum;
    multinomial: independent draws.
    """
    n = uniforms.shape[-1]
    strata = torch.arange(n, device=uniforms.device, dtype=uniforms.dtype)
    if kind == "systematic":
        return (uniforms[:, :1] + strata) / n
    if kind == "stratified":
        return (uniforms + strata) / n
    if kind == "multinomial":
        return uniforms
    raise ValueError(f"unknown resampling scheme {kind!r}: expected systematic, stratified or multinomial")


def resample_indices(log_weights: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
    """Ancestor index (B, P) of each new particle: inverse CDF of the weights at ``positions``."""
    cdf = torch.cumsum(log_weights.exp(), dim=-1)
    cdf = cdf / cdf[:, -1:]
    index = torch.searchsorted(cdf.contiguous(), positions.contiguous(), right=True)
    return index.clamp_max(log_weights.shape[-1] - 1)


def weighted_pose(poses: torch.Tensor, log_weights: torch.Tensor):
    """Weighted mean position and circular weighted mean heading (B, 3), and the weighted
    covariance (B, 3, 3) of (x, y, heading) about that mean, heading residuals wrapped to [-pi, pi)."""
    w = log_weights.exp()
    xy = (w[..., None] * poses[..., :2]).sum(1)
    heading = torch.atan2((w * torch.sin(poses[..., 2])).sum(1), (w * torch.cos(poses[..., 2])).sum(1))
    mean = torch.cat([xy, heading[:, None]], -1)
    residual = torch.cat([poses[..., :2] - xy[:, None], wrap_angle(poses[..., 2:] - heading[:, None, None])], -1)
    covariance = torch.einsum("bp,bpi,bpj->bij", w, residual, residual)
    return mean, 0.5 * (covariance + covariance.transpose(-1, -2))


def noise_jacobian(H, V, dt: float):
    """d(range, bearing) / d(control noise) = H_pose V as (a11, a12, a21, a22), from the landmark
    Jacobian ``H`` (h11, h12, h21, h22) and the position rows of d pose / d(v, w) ``V``
    (v11, v12, v21, v22); the heading row of ``V`` is (0, ``dt``)."""
    h11, h12, h21, h22 = H
    v11, v12, v21, v22 = V
    return (-(h11 * v11 + h12 * v21), -(h11 * v12 + h12 * v22), -(h21 * v11 + h22 * v21), -(h21 * v12 + h22 * v22) - dt)


def proposal_terms(A, innovation, S) -> torch.Tensor:
    """One observation's share of the FastSLAM 2.0 proposal in control-noise space.

    ``A`` (a11, a12, a21, a22) is d(range, bearing)/d(control noise); ``S`` (s11, s12, s22) the
    innovation covariance with the landmark's uncertainty; ``innovation`` (nu_r, nu_b). Returns
    (..., 7): the information ``A^T S^-1 A`` as (g11, g12, g22), ``A^T S^-1 nu`` (2),
    ``nu^T S^-1 nu`` and ``log det S``, to be summed over the observations of a particle."""
    s11, s12, s22 = S
    det = s11 * s22 - s12 * s12
    i11, i12, i22 = s22 / det, -s12 / det, s11 / det  # S^-1
    a11, a12, a21, a22 = A
    # columns of S^-1 A
    b11, b21 = i11 * a11 + i12 * a21, i12 * a11 + i22 * a21
    b12, b22 = i11 * a12 + i12 * a22, i12 * a12 + i22 * a22
    n1, n2 = innovation
    quad = (i11 * n1 + 2 * i12 * n2) * n1 + i22 * n2 * n2
    return torch.stack(
        [
            a11 * b11 + a21 * b21,
            a11 * b12 + a21 * b22,
            a12 * b12 + a22 * b22,
            b11 * n1 + b21 * n2,
            b12 * n1 + b22 * n2,
            quad,
            torch.log(det),
        ],
        -1,
    )


def sample_proposal(information, eta, v_var: float, w_var: float, noise):
    """Draw control noise from the FastSLAM 2.0 proposal N(C eta, C), ``C = (M^-1 + G)^-1`` with
    ``M = diag(v_var, w_var)`` and summed information ``G`` (g11, g12, g22) (..., 3): written as
    ``(I + M G)^-1 M`` so that a zero noise variance needs no inverse. ``noise`` (..., 2) are
    standard normals. Returns the draw (..., 2), ``eta^T C eta`` and ``log det (I + M G)``."""
    g11, g12, g22 = information.unbind(-1)
    det = (1 + v_var * g11) * (1 + w_var * g22) - v_var * w_var * g12 * g12
    c11 = (1 + w_var * g22) * v_var / det
    c12 = -g12 * v_var * w_var / det
    c22 = (1 + v_var * g11) * w_var / det
    e1, e2 = eta.unbind(-1)
    mean1, mean2 = c11 * e1 + c12 * e2, c12 * e1 + c22 * e2
    l11 = c11.clamp_min(0).sqrt()
    l21 = torch.where(l11 > 0, c12 / l11.clamp_min(1e-30), torch.zeros_like(c12))
    l22 = (c22 - l21 * l21).clamp_min(0).sqrt()
    draw = torch.stack([mean1 + l11 * noise[..., 0], mean2 + l21 * noise[..., 0] + l22 * noise[..., 1]], -1)
    return draw, e1 * mean1 + e2 * mean2, torch.log(det)
