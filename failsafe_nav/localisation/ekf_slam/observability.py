"""What a range-bearing measurement cannot see: the unobservable directions of the pose-landmark
system and the OC-EKF Jacobians that annihilate them (Huang, Mourikis and Roumeliotis, IJRR 29(5),
2010; the package docstring says why)."""

from __future__ import annotations

import torch


def unobservable_directions(pose: torch.Tensor, landmark: torch.Tensor) -> torch.Tensor:
    """The directions (..., 5, 3) of (x, y, heading, landmark x, landmark y) along which no
    range-bearing measurement changes: a translation in x, in y, and a rotation about the origin,
    for a robot at ``pose`` (..., 3) and a landmark at ``landmark`` (..., 2)."""
    one, zero = torch.ones_like(pose[..., 0]), torch.zeros_like(pose[..., 0])
    rows = [
        [one, zero, -pose[..., 1]],
        [zero, one, pose[..., 0]],
        [zero, zero, one],
        [one, zero, -landmark[..., 1]],
        [zero, one, landmark[..., 0]],
    ]
    return torch.stack([torch.stack(row, -1) for row in rows], -2)


def observability_constrained(H_pose, H_landmark, pose, first):
    """OC-EKF observation Jacobians: ``[H_pose H_landmark]`` (..., 2, 3), (..., 2, 2) projected onto
    the complement of :func:`unobservable_directions` at ``pose`` (..., 3) and the landmark's
    ``first`` estimate (..., 2), the closest Jacobians that see nothing along them."""
    # Written out, as a rank-one update: H's pose columns are minus its landmark ones, so it sees
    # nothing along the two translations and ``H N = [0, 0, c]`` with c = H n_rot; the third row of
    # (N^T N)^-1 N^T is m = [(ly - y)/2, (x - lx)/2, 1, (y - ly)/2, (lx - x)/2] / (1 + |p - l|^2 / 2),
    # so H* = H - c m^T. A batched 3x3 solve per pair cost a quarter of the chain's step.
    x, y, lx, ly = pose[..., 0], pose[..., 1], first[..., 0], first[..., 1]
    c = (  # (..., 2): what H sees along the rotation about the origin
        -y[..., None] * H_pose[..., 0]
        + x[..., None] * H_pose[..., 1]
        + H_pose[..., 2]
        - ly[..., None] * H_landmark[..., 0]
        + lx[..., None] * H_landmark[..., 1]
    )
    dx, dy = x - lx, y - ly
    scale = 1.0 / (1.0 + 0.5 * (dx * dx + dy * dy))
    m_pose = torch.stack([-0.5 * dy * scale, 0.5 * dx * scale, scale], -1)  # (..., 3)
    m_landmark = torch.stack([0.5 * dy * scale, -0.5 * dx * scale], -1)  # (..., 2)
    return H_pose - c[..., :, None] * m_pose[..., None, :], H_landmark - c[..., :, None] * m_landmark[..., None, :]
