"""What only training may see: the true state, for an asymmetric critic (Pinto et al. 2018).

The critic of an asymmetric actor-critic reads, besides the observation, what the robot cannot
know: how wrong its pose estimate is, where the goal truly is, and where the true landmarks around
it are. The actor never reads it (it reads ``observation`` alone), so the policy it learns still
acts on the belief; only the value baseline that shapes its advantages is better informed. The env
writes ``privileged_state`` only in the chain the trainer collects from (``RunParts.env(...,
training=True)``): validation, evaluation and ``load_policy`` never build it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from failsafe_nav.sim.kinematics import wrap_angle
from failsafe_nav.transforms.relative_goal import relative_goal

PRIVILEGED_STATE = "privileged_state"
# goal distances are divided by this (m): the default maps' start-goal distances are 10-30 m
GOAL_DISTANCE_SCALE = 10.0


def privileged_size(nearest: int) -> int:
    """Width of ``privileged_state``: pose error (3), true goal distance and heading (2), and per
    nearest landmark its range, the cosine and sine of its bearing, and whether it exists (4)."""
    return 5 + 4 * nearest


def privileged_state(
    pose: torch.Tensor,
    pose_estimate: torch.Tensor,
    goal: torch.Tensor,
    landmarks: torch.Tensor,
    landmark_mask: torch.Tensor,
    nearest: int,
    sensor_range: float,
) -> torch.Tensor:
    """(B, :func:`privileged_size`) from the true ``pose`` (B, 3), the ``pose_estimate`` (B, 3), the
    ``goal`` (B, 2) and the true map (``landmarks`` (B, L, 2) m, ``landmark_mask`` (B, L)).

    In the true robot frame: the estimate's position error (m) and heading error (rad / pi); the
    true goal distance (/ :data:`GOAL_DISTANCE_SCALE`) and heading (rad / pi); the ``nearest``
    landmarks by true distance, each as range / ``sensor_range`` (capped at 2), cos and sin of its
    bearing and 1, or four zeros where the map has fewer landmarks."""
    heading = pose[:, 2]
    cos, sin = torch.cos(heading), torch.sin(heading)
    error = pose_estimate[:, :2] - pose[:, :2]
    error_forward = cos * error[:, 0] + sin * error[:, 1]
    error_left = -sin * error[:, 0] + cos * error[:, 1]
    error_heading = wrap_angle(pose_estimate[:, 2] - heading) / torch.pi
    goal_distance, goal_heading = relative_goal(pose, goal)

    delta = landmarks - pose[:, None, :2]
    distance = torch.linalg.vector_norm(delta, dim=-1).masked_fill(~landmark_mask, float("inf"))
    count = min(nearest, landmarks.shape[1])
    distance, index = torch.topk(distance, count, dim=-1, largest=False)  # (B, count), nearest first
    delta = delta.gather(1, index[..., None].expand(-1, -1, 2))
    present = torch.isfinite(distance)
    bearing = torch.atan2(delta[..., 1], delta[..., 0]) - heading[:, None]
    features = (
        torch.stack(
            [
                (distance / sensor_range).clamp(max=2.0),
                torch.cos(bearing),
                torch.sin(bearing),
                torch.ones_like(bearing),
            ],
            -1,
        )
        * present[..., None]
    )
    features = torch.nn.functional.pad(features, (0, 0, 0, nearest - count))  # a map with fewer slots
    own = torch.stack([error_forward, error_left, error_heading], -1)
    goal_part = torch.cat([goal_distance / GOAL_DISTANCE_SCALE, goal_heading / torch.pi], -1)
    return torch.cat([own, goal_part, features.flatten(1)], -1)


class PrivilegedState(Transform):
    """Writes ``privileged_state`` (:func:`privileged_state`) from the true ``pose``, the
    ``pose_estimate``, the ``goal`` and the simulator's own map (the base env's ``landmarks``)."""

    def __init__(self, nearest: int = 8):
        super().__init__(in_keys=["pose", "pose_estimate", "goal"], out_keys=[PRIVILEGED_STATE])
        self.nearest = nearest

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        base = self.parent.base_env  # the true map lives in the simulator, not in the tensordict
        state = privileged_state(
            next_tensordict.get("pose"),
            next_tensordict.get("pose_estimate"),
            next_tensordict.get("goal"),
            base.landmarks,
            base.landmark_mask,
            self.nearest,
            base.sensor_range,
        )
        return next_tensordict.set(PRIVILEGED_STATE, state)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)  # every row, as RelativeGoal does (rows.py)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, privileged_size(self.nearest))
        observation_spec[PRIVILEGED_STATE] = Unbounded(shape, device=observation_spec.device)
        return observation_spec
