"""Odometry integration from the known start pose: drifts without bound, and says so."""

from __future__ import annotations

from typing import Annotated

import torch
from tensordict import TensorDictBase

from failsafe_nav.arguments import checked, non_negative, positive
from failsafe_nav.localisation.base import Localiser
from failsafe_nav.sim.kinematics import unicycle_jacobians, unicycle_step


def control_noise(v_std: float, w_std: float, like: torch.Tensor) -> torch.Tensor:
    """The diagonal control-noise covariance diag(v_std^2, w_std^2) (2, 2) on ``like``'s device."""
    return torch.diag(torch.tensor([v_std**2, w_std**2], dtype=like.dtype, device=like.device))


def propagate_pose_covariance(covariance, pose, odometry, dt: float, noise: torch.Tensor) -> torch.Tensor:
    """First-order propagation ``G Sigma G^T + V M V^T`` of pose covariances (B, 3, 3) through one
    unicycle step from ``pose`` (B, 3) with commanded ``odometry`` (B, 2), control noise ``noise`` (2, 2)."""
    G, V = unicycle_jacobians(pose, odometry[:, 0], odometry[:, 1], dt)
    return G @ covariance @ G.transpose(-1, -2) + V @ noise @ V.transpose(-1, -2)


class DeadReckoningLocaliser(Localiser):
    """Integrates the commanded (v m/s, w rad/s) in ``odometry`` over ``dt`` s with the exact
    unicycle model. Ignores landmarks entirely: the lower bound any real localiser must beat.

    ``pose_covariance`` grows by first-order propagation of the assumed odometry noise
    ``v_std`` (m/s), ``w_std`` (rad/s), each scaled by ``motion_noise_scale``, through the
    unicycle's Jacobians."""

    RUNTIME_STATE = ("estimate", "covariance")

    @checked
    def __init__(
        self,
        dt: Annotated[float, positive()] = 0.25,
        v_std: Annotated[float, non_negative()] = 0.05,
        w_std: Annotated[float, non_negative()] = 0.05,
        motion_noise_scale: Annotated[float, non_negative()] = 1.0,
    ):
        super().__init__()
        self.dt = float(dt)
        self.v_std, self.w_std = float(v_std) * motion_noise_scale, float(w_std) * motion_noise_scale
        self.register_buffer("estimate", torch.zeros(0, 3), persistent=False)
        self.register_buffer("covariance", torch.zeros(0, 3, 3), persistent=False)

    def allocate(self, batch, tensordict, device):
        self.estimate = torch.zeros(batch, 3, device=device)
        self.covariance = torch.zeros(batch, 3, 3, device=device)

    def initialise(self, rows, start_pose, tensordict):
        self.estimate[rows] = start_pose
        self.covariance[rows] = 0.0

    def update(self, tensordict: TensorDictBase) -> None:
        odometry = tensordict.get("odometry")
        noise = control_noise(self.v_std, self.w_std, self.estimate)
        self.covariance = propagate_pose_covariance(self.covariance, self.estimate, odometry, self.dt, noise)
        self.estimate = unicycle_step(self.estimate, odometry[:, 0], odometry[:, 1], self.dt)

    def outputs(self, tensordict):
        return {self.out_key: self.estimate.clone(), self.covariance_key: self.covariance.clone()}
