"""Goal distance and heading as the robot believes them."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from failsafe_nav.sim.kinematics import wrap_angle


def relative_goal(pose: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Distance (B, 1) in m and heading (B, 1) in rad, wrapped to [-pi, pi), of ``goal`` (B, 2)
    seen from ``pose`` (B, 3)."""
    delta = goal - pose[:, :2]
    distance = torch.linalg.vector_norm(delta, dim=-1, keepdim=True)
    heading = wrap_angle(torch.atan2(delta[:, 1], delta[:, 0]) - pose[:, 2])[:, None]
    return distance, heading


class RelativeGoal(Transform):
    """Writes ``goal_distance`` (m) and ``goal_heading`` (rad) from ``pose_estimate`` and ``goal``.

    The goal is in the world frame, so these are only as good as the pose estimate."""

    def __init__(self, pose_key: str = "pose_estimate"):
        super().__init__(in_keys=[pose_key, "goal"], out_keys=["goal_distance", "goal_heading"])

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        distance, heading = relative_goal(next_tensordict.get(self.in_keys[0]), next_tensordict.get("goal"))
        next_tensordict.set("goal_distance", distance)
        next_tensordict.set("goal_heading", heading)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        # every row, not only the reset ones (rows.py): at B <= 1024 gathering them costs more than this
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch, device = observation_spec.shape, observation_spec.device
        for key in self.out_keys:
            observation_spec[key] = Unbounded((*batch, 1), device=device)
        return observation_spec
