"""The range-bearing measurement model both SLAM filters share (FastSLAM's per-particle landmark
EKFs, EKF-SLAM's joint state): the predicted range and bearing of a landmark with its Jacobians, the
innovation's covariance and Mahalanobis distance, and the inverse model that places a new landmark.

Shapes: poses (..., 3) (x m, y m, heading rad); landmark means (..., 2) m; 2x2 symmetric covariances
as their three entries ``(a, b, c)`` for ``[[a, b], [b, c]]``, written out in closed form (batched
``torch.linalg`` over millions of tiny matrices is an order of magnitude slower on a CPU). Names
follow Thrun, Burgard and Fox, *Probabilistic Robotics*, ch. 10 and 13.
"""

from __future__ import annotations

import math

import torch

from failsafe_nav.sim.kinematics import wrap_angle

MIN_RANGE = 1e-3  # m: below this the range-bearing Jacobian is singular


def predict_measurement(poses: torch.Tensor, means: torch.Tensor):
    """Expected range (m), bearing (rad) of landmarks ``means`` (..., 2) seen from ``poses``
    (..., 3), and the Jacobian ``H`` (h11, h12, h21, h22) of (range, bearing) w.r.t. the landmark."""
    dx = means[..., 0] - poses[..., 0]
    dy = means[..., 1] - poses[..., 1]
    q = (dx * dx + dy * dy).clamp_min(MIN_RANGE**2)
    r = q.sqrt()
    bearing = wrap_angle(torch.atan2(dy, dx) - poses[..., 2])
    return r, bearing, (dx / r, dy / r, -dy / q, dx / q)


def innovation_covariance(H, cov: torch.Tensor, range_var: float, bearing_var: float):
    """``S = H Sigma H^T + R`` as (s11, s12, s22), and ``P = H Sigma`` as (p11, p12, p21, p22)."""
    h11, h12, h21, h22 = H
    a, b, c = cov.unbind(-1)
    p11, p12 = h11 * a + h12 * b, h11 * b + h12 * c
    p21, p22 = h21 * a + h22 * b, h21 * b + h22 * c
    s11 = p11 * h11 + p12 * h12 + range_var
    s12 = p11 * h21 + p12 * h22
    s22 = p21 * h21 + p22 * h22 + bearing_var
    return (s11, s12, s22), (p11, p12, p21, p22)


def mahalanobis_squared(innovation: tuple[torch.Tensor, torch.Tensor], S) -> torch.Tensor:
    """``nu^T S^-1 nu`` for 2-D innovations ``nu`` and covariances ``S`` = (s11, s12, s22)."""
    s11, s12, s22 = S
    n1, n2 = innovation
    return (s22 * n1 * n1 - 2 * s12 * n1 * n2 + s11 * n2 * n2) / (s11 * s22 - s12 * s12)


def gaussian_log_likelihood(innovation: tuple[torch.Tensor, torch.Tensor], S) -> torch.Tensor:
    """log N(nu; 0, S) for 2-D innovations ``nu`` and covariances ``S`` = (s11, s12, s22)."""
    s11, s12, s22 = S
    return -0.5 * mahalanobis_squared(innovation, S) - 0.5 * torch.log(s11 * s22 - s12 * s12) - math.log(2 * math.pi)


def pose_jacobian(H) -> torch.Tensor:
    """Jacobian (..., 2, 3) of (range, bearing) w.r.t. the robot pose, from the landmark one ``H``."""
    h11, h12, h21, h22 = H
    zero = torch.zeros_like(h11)
    return torch.stack([torch.stack([-h11, -h12, zero], -1), torch.stack([-h21, -h22, zero - 1], -1)], -2)


def observation_model(pose: torch.Tensor, landmark: torch.Tensor):
    """Predicted (range m, bearing rad) (..., 2) of ``landmark`` (..., 2) from ``pose`` (..., 3) and
    the Jacobians w.r.t. the pose (..., 2, 3) and the landmark (..., 2, 2)."""
    r_hat, b_hat, H = predict_measurement(pose, landmark)
    h11, h12, h21, h22 = H
    H_landmark = torch.stack([torch.stack([h11, h12], -1), torch.stack([h21, h22], -1)], -2)
    return torch.stack([r_hat, b_hat], -1), pose_jacobian(H), H_landmark


def inverse_observation(pose: torch.Tensor, ranges: torch.Tensor, bearing: torch.Tensor):
    """A landmark's position (..., 2) from ``pose`` (..., 3) and its (range, bearing) (...), and the
    Jacobians of that position w.r.t. the pose (..., 2, 3) and the measurement (..., 2, 2)."""
    angle = pose[..., 2] + bearing
    cos, sin = torch.cos(angle), torch.sin(angle)
    position = torch.stack([pose[..., 0] + ranges * cos, pose[..., 1] + ranges * sin], -1)
    r = ranges.clamp_min(MIN_RANGE)  # the bearing's lever arm: a zero range would make it singular
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    G_pose = torch.stack([torch.stack([one, zero, -ranges * sin], -1), torch.stack([zero, one, ranges * cos], -1)], -2)
    G_measurement = torch.stack([torch.stack([cos, -r * sin], -1), torch.stack([sin, r * cos], -1)], -2)
    return position, G_pose, G_measurement
