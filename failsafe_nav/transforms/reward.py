"""Reward and termination: the paper's equation (3), with its case order."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform


class FailsafeReward(Transform):
    """Per step, the first case that holds:

    1. ``r_lost`` if fewer than ``min_landmarks`` landmarks are visible (only with ``penalise_lost``);
    2. ``r_collision`` on a collision;
    3. ``r_goal`` if the *believed* goal distance is below ``goal_tolerance`` m;
    4. ``distance_factor * (d_{t-1} - d_t)`` with d the believed goal distance (m).

    Terminates on collision, on believed goal, and on lost when ``terminate_on_lost``. Writes
    ``lost``, ``reached_goal`` (believed) and ``success``: the episode ended with the *true*
    distance to the goal within tolerance, so a robot that only believes it arrived is no success.
    Place it after the StepCounter so ``success`` also sees truncation.
    """

    def __init__(
        self,
        r_lost: float = -300.0,
        r_collision: float = -300.0,
        r_goal: float = 600.0,
        distance_factor: float = 10.0,
        goal_tolerance: float = 0.5,
        min_landmarks: int = 2,
        terminate_on_lost: bool = True,
        penalise_lost: bool = True,
    ):
        super().__init__(
            in_keys=["landmark_visible", "collision", "goal_distance", "pose", "goal"],
            out_keys=["reward", "lost", "reached_goal", "success"],
        )
        self.r_lost, self.r_collision, self.r_goal = float(r_lost), float(r_collision), float(r_goal)
        self.distance_factor, self.goal_tolerance = float(distance_factor), float(goal_tolerance)
        self.min_landmarks = int(min_landmarks)
        self.terminate_on_lost, self.penalise_lost = bool(terminate_on_lost), bool(penalise_lost)

    def _flags(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        lost = td.get("landmark_visible").sum(-1, keepdim=True) < self.min_landmarks
        reached = td.get("goal_distance") < self.goal_tolerance
        return lost, reached

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        lost, reached = self._flags(next_tensordict)
        collision = next_tensordict.get("collision")
        previous = tensordict.get("goal_distance", None)
        if previous is None:
            raise KeyError("FailsafeReward needs 'goal_distance' of the previous step in the input tensordict")
        distance = next_tensordict.get("goal_distance")
        reward = self.distance_factor * (previous - distance)
        reward = torch.where(reached, torch.full_like(reward, self.r_goal), reward)
        reward = torch.where(collision, torch.full_like(reward, self.r_collision), reward)
        if self.penalise_lost:
            reward = torch.where(lost, torch.full_like(reward, self.r_lost), reward)

        ends = collision | reached
        if self.terminate_on_lost:
            ends = ends | lost
        terminated = next_tensordict.get("terminated") | ends
        done = next_tensordict.get("done") | terminated
        true_gap = torch.linalg.vector_norm(next_tensordict.get("goal") - next_tensordict.get("pose")[:, :2], dim=-1, keepdim=True)
        next_tensordict.update(
            {
                "reward": reward,
                "terminated": terminated,
                "done": done,
                "lost": lost,
                "reached_goal": reached,
                "success": done & (true_gap < self.goal_tolerance),
            }
        )
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        lost, reached = self._flags(tensordict_reset)
        tensordict_reset.set("lost", lost)
        tensordict_reset.set("reached_goal", reached)
        tensordict_reset.set("success", torch.zeros_like(lost))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for key in ("lost", "reached_goal", "success"):
            observation_spec[key] = Categorical(
                2, (*observation_spec.shape, 1), dtype=torch.bool, device=observation_spec.device
            )
        return observation_spec
