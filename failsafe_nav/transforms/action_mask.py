"""A safety mask from the robot's own scan: the actions after which no way on stays clear of the
landmarks it sees are forbidden (``agent.action_mask``, a lever of issue 40, reported separately
from the paper's agent)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform

from failsafe_nav.sim.kinematics import unicycle_step

ACTION_MASK = "action_mask"


def escape_paths(action_table: torch.Tensor, dt: float, horizon: int) -> torch.Tensor:
    """(A, A, H, 2): the robot's positions at the ends of ``horizon`` steps of ``dt`` s that start
    with action a (row) and then hold action c (column) of ``action_table`` (A, 2; v m/s, w rad/s),
    in the robot's frame at the start (x ahead, y to the left; m). The robot cannot stop (every
    action moves it), so a step is only safe if some way on from it stays clear."""
    actions = action_table.shape[0]
    first = action_table[:, None].expand(actions, actions, 2)
    then = action_table[None, :].expand(actions, actions, 2)
    pose = torch.zeros(actions, actions, 3, dtype=action_table.dtype, device=action_table.device)
    points = []
    for step in range(horizon):  # a handful of steps, once per chain
        command = first if step == 0 else then
        pose = unicycle_step(pose, command[..., 0], command[..., 1], dt)
        points.append(pose[..., :2])
    return torch.stack(points, dim=2)


def safe_actions(
    ranges: torch.Tensor, bearings: torch.Tensor, visible: torch.Tensor, paths: torch.Tensor, clearance: float
) -> torch.Tensor:
    """(B, A) bool: True where some path of ``paths`` (A, C, H, 2, :func:`escape_paths`) that starts
    with action a keeps more than ``clearance`` m from every visible landmark of the scan (``ranges``
    m, ``bearings`` rad, robot frame, ``visible``: all (B, L)) at each of its step ends. A row where
    no action is safe allows every action (a mask that forbids everything would leave the policy
    nothing to choose; it collides either way)."""
    landmarks = torch.stack((ranges * torch.cos(bearings), ranges * torch.sin(bearings)), dim=-1)  # (B, L, 2)
    actions, paths_per_action, steps, _ = paths.shape
    points = paths.reshape(1, -1, 1, 2)  # (1, A * C * H, 1, 2)
    gap = torch.linalg.vector_norm(landmarks[:, None] - points, dim=-1)  # (B, A * C * H, L)
    blocked = ((gap <= clearance) & visible[:, None]).any(-1).view(-1, actions, paths_per_action, steps)
    safe = (~blocked.any(-1)).any(-1)  # some path from a clear at every step end
    return safe | ~safe.any(-1, keepdim=True)


class ActionMask(Transform):
    """Writes ``action_mask`` (B, A) bool from the scan (``landmark_range``, ``landmark_bearing``,
    ``landmark_visible``; the robot's own measurements, no map and no pose). Action a is False when
    every path that starts with it and then holds one action for ``horizon - 1`` steps
    (:func:`escape_paths`) ends a step within ``landmark_radius + robot_radius + margin`` m of a
    sensed landmark: the simulator's collision test (sim/env.py). The robot drives at a fixed speed
    and turns at most 2 rad/s (a 0.5 m radius), so a mask of one step ahead comes too late: at
    ``horizon=1`` it forbids the straight step into a landmark 1.1 m ahead only when every turn
    also hits it. With a noiseless scan and motion, a masked policy hits no landmark it sees while
    some action was safe; noise, unseen landmarks and the world's bounds remain. The policy's argmax
    and its random actions read the mask (TorchRL's ``QValueModule`` and ``EGreedyModule``,
    ``action_mask_key``); the TD target does not (a shield in front of the learned values,
    Alshiekh et al. 2018)."""

    def __init__(self, margin: float = 0.0, horizon: int = 8):
        super().__init__(in_keys=["landmark_range", "landmark_bearing", "landmark_visible"], out_keys=[ACTION_MASK])
        self.margin, self.horizon = float(margin), int(horizon)
        self._paths: torch.Tensor | None = None

    def _geometry(self) -> tuple[torch.Tensor, float]:
        base = self.parent.base_env  # the action table, step and radii are the simulator's
        if self._paths is None:
            self._paths = escape_paths(base.action_table, base.dt, self.horizon)
        return self._paths, base.landmark_radius + base.robot_radius + self.margin

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        paths, clearance = self._geometry()
        ranges, bearings, visible = (next_tensordict.get(key) for key in self.in_keys)
        next_tensordict.set(ACTION_MASK, safe_actions(ranges, bearings, visible, paths.to(ranges.device), clearance))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch, device = observation_spec.shape, observation_spec.device
        actions = self.parent.base_env.action_table.shape[0]
        observation_spec[ACTION_MASK] = Categorical(2, (*batch, actions), dtype=torch.bool, device=device)
        return observation_spec
