"""The free Gaussian algebra of EKF-SLAM's joint state, batched over envs: the state columns of map
slots, products with the sparse stacked observation Jacobian, the joint innovation and the
Joseph-form correction. Free of the filter's own state: every function takes what it works on."""

from __future__ import annotations

import torch

POSE = 3  # state entries of the pose


def landmark_columns(slots: torch.Tensor, map_start: int = POSE) -> torch.Tensor:
    """State indices (..., 2) of the x and y of map ``slots`` (...), the map starting at ``map_start``."""
    first = map_start + 2 * slots
    return torch.stack([first, first + 1], -1)


def times_h_transpose(matrix: torch.Tensor, H_pose, H_landmark, columns) -> torch.Tensor:
    """``matrix H^T`` (B, n, 2K) for the sparse stacked Jacobian ``H`` (2K, n) whose block k
    is ``H_pose`` (B, K, 2, 3) on the pose and ``H_landmark`` (B, K, 2, 2) on state ``columns``
    (B, K, 2); ``matrix`` is (B, n, n)."""
    batch, n = matrix.shape[:2]
    k = columns.shape[1]
    picked = matrix.gather(2, columns.reshape(batch, 1, 2 * k).expand(batch, n, 2 * k)).view(batch, n, k, 2)
    x, y = picked[..., 0], picked[..., 1]  # (B, n, K); written out: a broadcast product-and-sum is 10x slower on a CPU
    h = H_landmark[:, None]  # (B, 1, K, 2, 2)
    landmark_part = torch.stack([x * h[..., 0, 0] + y * h[..., 0, 1], x * h[..., 1, 0] + y * h[..., 1, 1]], -1).reshape(
        batch, n, 2 * k
    )
    return torch.baddbmm(landmark_part, matrix[:, :, :POSE], H_pose.reshape(batch, 2 * k, POSE).transpose(1, 2))


def h_times(matrix: torch.Tensor, H_pose, H_landmark, columns) -> torch.Tensor:
    """``H matrix`` (B, 2K, m) for ``matrix`` (B, n, m) and the sparse ``H`` of :func:`times_h_transpose`."""
    batch, _, m = matrix.shape
    k = columns.shape[1]
    picked = matrix.gather(1, columns.reshape(batch, 2 * k, 1).expand(batch, 2 * k, m)).view(batch, k, 2, m)
    x, y = picked[:, :, 0], picked[:, :, 1]  # (B, K, m)
    h = H_landmark[..., None]  # (B, K, 2, 2, 1)
    landmark_part = torch.stack(
        [h[:, :, 0, 0] * x + h[:, :, 0, 1] * y, h[:, :, 1, 0] * x + h[:, :, 1, 1] * y], 2
    ).reshape(batch, 2 * k, m)
    return torch.baddbmm(landmark_part, H_pose.reshape(batch, 2 * k, POSE), matrix[:, :POSE])


def joint_innovation(covariance, H_pose, H_landmark, columns, noise):
    """``C = Sigma H^T`` (B, n, 2K) and the innovation covariance ``S = H C + R`` (B, 2K, 2K) of the
    stacked observations: Jacobian blocks as :func:`times_h_transpose`, diagonal measurement
    variances ``noise`` (B, 2K)."""
    cross = times_h_transpose(covariance, H_pose, H_landmark, columns)
    S = h_times(cross, H_pose, H_landmark, columns) + torch.diag_embed(noise)
    return cross, 0.5 * (S + S.transpose(-1, -2))


def joseph_update(mean, covariance, innovation, cross, S, out=None):
    """One joint EKF correction of ``mean`` (B, n) and ``covariance`` (B, n, n) by the stacked
    ``innovation`` (B, 2K) with ``cross`` and ``S`` of :func:`joint_innovation`. Rows whose
    Jacobian is zero (padding) change nothing.

    The Joseph form ``(I - K H) Sigma (I - K H)^T + K R K^T``, symmetric and positive
    semi-definite for any gain ``K``, expanded with ``C = Sigma H^T`` and ``S = H C + R`` to
    ``Sigma - K C^T - (C - K S) K^T``: two (n x 2K x n) products instead of three and no dense H.
    Returns the new mean and covariance; the covariance is written into ``out`` (B, n, n) where
    given (``covariance`` itself may be it: it is read once, by the first product), which saves a
    pass over the filter's largest array and gives the same numbers to the bit."""
    # an env whose S is not numerically positive definite (a diverged estimate) skips this
    # correction instead of stopping the batch; no host read decides it
    cholesky, info = torch.linalg.cholesky_ex(S)
    failed = (info != 0)[:, None, None]
    cholesky = torch.where(failed, torch.eye(S.shape[-1], dtype=S.dtype, device=S.device), cholesky)
    gain = torch.cholesky_solve(cross.transpose(-1, -2), cholesky).transpose(-1, -2)  # (B, n, 2K)
    gain = torch.where(failed, 0.0, gain)
    mean = mean + (gain @ innovation[..., None]).squeeze(-1)
    residual = (
        cross - gain @ S
    )  # C - K S: zero for the exact gain, kept so that rounding in K cannot break symmetry or definiteness
    corrected = torch.baddbmm(covariance, gain, cross.transpose(-1, -2), alpha=-1)
    corrected.baddbmm_(residual, gain.transpose(-1, -2), alpha=-1)
    # (A + A^T) / 2 with its two roundings, as 0.5 * (A + A^T) takes them
    symmetric = torch.add(corrected, corrected.transpose(-1, -2), out=out)
    return mean, symmetric.mul_(0.5)
