"""Odometry integration from the known start pose: drifts without bound."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from failsafe_nav.localisation.base import Localiser
from failsafe_nav.sim.kinematics import unicycle_step


class DeadReckoningLocaliser(Localiser):
    """Integrates the commanded (v m/s, w rad/s) in ``odometry`` over ``dt`` s with the exact
    unicycle model. Ignores landmarks entirely: the lower bound any real localiser must beat."""

    RUNTIME_STATE = ("estimate",)

    def __init__(self, dt: float = 0.25):
        super().__init__()
        self.dt = float(dt)
        self.register_buffer("estimate", torch.zeros(0, 3), persistent=False)

    def _initialised(self, batch: int) -> bool:
        return self.estimate.shape[0] == batch

    def initialise(self, rows, start_pose, tensordict):
        batch = tensordict.batch_size[0]
        if not self._initialised(batch):
            self.estimate = torch.zeros(batch, 3, device=start_pose.device)
        self.estimate[rows] = start_pose

    def update(self, tensordict: TensorDictBase) -> None:
        odometry = tensordict.get("odometry")
        self.estimate = unicycle_step(self.estimate, odometry[:, 0], odometry[:, 1], self.dt)

    def outputs(self, tensordict):
        return {self.out_key: self.estimate.clone()}
