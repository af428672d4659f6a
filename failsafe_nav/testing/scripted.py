"""Hand-written policies: references for tests, benchmarks and sanity checks."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase


class GoalSeekingPolicy:
    """Turns towards the believed goal and drives straight at it, blind to landmarks.

    Picks the angular velocity (rad/s) from the action set closest to ``goal_heading / dt``,
    at the first linear velocity. A map where this succeeds is a map where neither obstacle
    avoidance nor localisation-awareness matters.
    """

    def __init__(self, angular_velocities, dt: float):
        self.angular = torch.as_tensor(list(angular_velocities), dtype=torch.float32)
        self.dt = float(dt)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        wanted = tensordict.get("goal_heading") / self.dt  # (B, 1)
        angular = self.angular.to(wanted.device)
        action = (wanted - angular).abs().argmin(-1)
        tensordict.set("action", action)
        return tensordict
