"""The belief's spread and its honesty: the position's uncertainty and worst-direction standard
deviation, the position NEES, and the chi-square points the filters gate with and the evaluation
tests honesty against."""

from __future__ import annotations

import torch

# chi-square points with 2 degrees of freedom, the project's one copy: the 95% bound an honest filter's
# position NEES stays below 95% of the time, the 99% gate of a re-observation, and the 99.99% gate
# beyond which (from every mapped landmark) EKF-SLAM opens a new landmark
CHI2_2DOF_95 = 5.991
CHI2_2DOF_99 = 9.21
CHI2_2DOF_9999 = 18.42


def position_uncertainty(covariance: torch.Tensor) -> torch.Tensor:
    """sqrt of the trace of the position block of ``covariance`` (B, 3, 3): (B, 1) in m."""
    trace = covariance[:, 0, 0] + covariance[:, 1, 1]
    return trace.clamp_min(0).sqrt()[:, None]


def position_std(covariance: torch.Tensor) -> torch.Tensor:
    """The largest standard deviation (B, 1) in m of the position block of ``covariance`` (B, 3, 3):
    sqrt of its largest eigenvalue, the belief's spread along its worst direction."""
    return largest_std(covariance[:, 0, 0], covariance[:, 0, 1], covariance[:, 1, 1])[:, None]


def largest_std(xx: torch.Tensor, xy: torch.Tensor, yy: torch.Tensor) -> torch.Tensor:
    """sqrt of the largest eigenvalue of the 2 x 2 covariances ``[[xx, xy], [xy, yy]]`` (m^2, any
    shape): the standard deviation in m along the worst direction."""
    largest = 0.5 * (xx + yy) + torch.sqrt(0.25 * (xx - yy).square() + xy.square())
    return largest.clamp_min(0).sqrt()


SINGULAR_DETERMINANT = 1e-18  # m^4: a position covariance this flat claims certainty, so its NEES is undefined


def position_nees(estimate: torch.Tensor, truth: torch.Tensor, covariance: torch.Tensor) -> torch.Tensor:
    """Normalised estimation error squared ``e^T Sigma^-1 e`` of the position (B,) for estimated
    and true poses (B, 3) and the believed ``covariance`` (B, 3, 3); NaN where the position
    block is singular (ground truth reports zeros: NEES has no meaning there)."""
    e1, e2 = estimate[:, 0] - truth[:, 0], estimate[:, 1] - truth[:, 1]
    a, b, c = covariance[:, 0, 0].double(), covariance[:, 0, 1].double(), covariance[:, 1, 1].double()
    det = a * c - b * b
    nees = (c * e1 * e1 - 2 * b * e1 * e2 + a * e2 * e2) / det
    return torch.where(det > SINGULAR_DETERMINANT, nees, torch.nan).float()
