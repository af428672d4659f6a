"""A safety mask from the robot's own scan: the actions after which no way on stays clear of the
landmarks it sees for ever are forbidden (``agent.action_mask``, a lever of issue 40, reported separately
from the paper's agent)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform

from failsafe_nav.devices import host_reads_are_free
from failsafe_nav.sim.kinematics import unicycle_step

ACTION_MASK = "action_mask"


def escape_loops(action_table: torch.Tensor, dt: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Where each action of ``action_table`` (A, 2; v m/s, w rad/s) takes the robot in ``dt`` s,
    ``ends`` (A, 2), and the circles it can then hold for ever at the sharpest turns, left and right:
    their ``centres`` (A, C, 2) and ``radii`` (C,), all in the robot's frame at the start (x ahead,
    y to the left; m).

    The robot cannot stop (every action moves it), and a circle at a fixed turn is the one path it
    can follow for ever: once clear, it stays clear from every point on it. So an action after
    which such a circle is clear leaves, in a static world, a clear way on from every step after."""
    sharpest = action_table[:, 1].abs().max()
    if float(sharpest) == 0:
        raise ValueError("an action mask needs a turning action: every action of the table drives straight")
    turns = action_table[action_table[:, 1].abs() == sharpest]  # (C, 2): hard left and hard right
    start = torch.zeros(action_table.shape[0], 3, dtype=action_table.dtype, device=action_table.device)
    end = unicycle_step(start, action_table[:, 0], action_table[:, 1], dt)  # (A, 3)
    radii = turns[:, 0] / turns[:, 1].abs()  # (C,) m
    side = torch.sign(turns[:, 1])  # +1 left, -1 right: the centre lies on that side of the heading
    heading = end[:, None, 2]
    normal = torch.stack((-torch.sin(heading), torch.cos(heading)), dim=-1)  # (A, 1, 2), to the left
    centres = end[:, None, :2] + (side * radii)[None, :, None] * normal
    return end[:, :2], centres, radii


def in_view(
    ranges: torch.Tensor, bearings: torch.Tensor, visible: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The scan cut to K columns, K the most landmarks one row sees (at least 1): each row's visible
    landmarks and, where it sees fewer, some unseen ones that stay masked. The minima over the
    visible landmarks are the same to the bit, over far fewer pairs (a map's 50 slots, 2-11 in
    view). On the CPU only: K is a host read, which a GPU step avoids."""
    if not host_reads_are_free(visible):
        return ranges, bearings, visible
    most = max(int(visible.sum(-1).max()), 1)
    if most == visible.shape[-1]:
        return ranges, bearings, visible
    columns = visible.to(torch.uint8).topk(most, dim=-1, sorted=False).indices  # the visible first
    return ranges.gather(-1, columns), bearings.gather(-1, columns), visible.gather(-1, columns)


def clearances(
    ranges: torch.Tensor,
    bearings: torch.Tensor,
    visible: torch.Tensor,
    loops: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
) -> torch.Tensor:
    """(B, A) m: how far action a keeps from every visible landmark of the scan (``ranges`` m,
    ``bearings`` rad, robot frame, ``visible``: all (B, L)): the smaller of its step end's distance
    and the larger of its two circles' (``loops``, :func:`escape_loops`; a landmark's distance to a
    whole circle is | |p - centre| - radius |); inf with nothing in view."""
    ends, centres, radii = loops
    ranges, bearings, visible = in_view(ranges, bearings, visible)
    landmarks = torch.stack((ranges * torch.cos(bearings), ranges * torch.sin(bearings)), dim=-1)  # (B, L, 2)
    unseen = ~visible[:, None]  # (B, 1, L)
    first = torch.linalg.vector_norm(landmarks[:, None] - ends[None, :, None], dim=-1)  # (B, A, L)
    first = first.masked_fill(unseen, float("inf")).amin(-1)
    actions, turns, _ = centres.shape
    to_centre = torch.linalg.vector_norm(landmarks[:, None] - centres.reshape(1, -1, 1, 2), dim=-1)  # (B, A*C, L)
    to_circle = (to_centre - radii.repeat(actions)[None, :, None]).abs().masked_fill(unseen, float("inf"))
    best_loop = to_circle.amin(-1).view(-1, actions, turns).amax(-1)  # (B, A)
    return torch.minimum(first, best_loop)


def safe_actions(
    ranges: torch.Tensor,
    bearings: torch.Tensor,
    visible: torch.Tensor,
    loops: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    clearance: float,
    best_when_cornered: bool = True,
) -> torch.Tensor:
    """(B, A) bool: True where action a keeps more than ``clearance`` m from every landmark in view
    (:func:`clearances`). A row where none does (cornered: the noise of the scan and the motion can
    put the robot there) allows the action or actions that keep the most, so the policy still has a
    choice and it is the least bad; with ``best_when_cornered`` False such a row is all False."""
    kept = clearances(ranges, bearings, visible, loops)
    safe = kept > clearance
    if not best_when_cornered:
        return safe
    best = kept == kept.amax(-1, keepdim=True)
    return torch.where(safe.any(-1, keepdim=True), safe, best)


class ActionMask(Transform):
    """Writes ``action_mask`` (B, A) bool from the scan (``landmark_range``, ``landmark_bearing``,
    ``landmark_visible``; the robot's own measurements, no map and no pose). Action a is False when
    its step ends within ``landmark_radius + robot_radius + margin`` m of a sensed landmark (the
    simulator's collision test, sim/env.py) or when after it both circles at the sharpest turn come
    that close (:func:`escape_loops`). The robot drives at a fixed speed, so a mask of one step
    ahead comes too late (into a landmark 1.1 m ahead every turn hits it too); a clear circle can be
    followed for ever. With a noiseless scan and motion a masked policy is never cornered and hits
    no landmark; the margin covers the noise, and where the noise corners it anyway, the actions
    that keep the most distance are allowed. The world's bounds remain. The policy's argmax
    and its random actions read the mask (TorchRL's ``QValueModule`` and ``EGreedyModule``,
    ``action_mask_key``); the TD target does not (a shield in front of the learned values,
    Alshiekh et al. 2018)."""

    def __init__(self, margin: float = 0.25):
        super().__init__(in_keys=["landmark_range", "landmark_bearing", "landmark_visible"], out_keys=[ACTION_MASK])
        self.margin = float(margin)
        self._loops: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    def _geometry(self) -> tuple[tuple[torch.Tensor, torch.Tensor, torch.Tensor], float]:
        base = self.parent.base_env  # the action table (on the env's device), step and radii are the simulator's
        if self._loops is None:
            self._loops = escape_loops(base.action_table, base.dt)
        return self._loops, base.landmark_radius + base.robot_radius + self.margin

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        loops, clearance = self._geometry()
        ranges, bearings, visible = (next_tensordict.get(key) for key in self.in_keys)
        next_tensordict.set(ACTION_MASK, safe_actions(ranges, bearings, visible, loops, clearance))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch, device = observation_spec.shape, observation_spec.device
        actions = self.parent.base_env.action_table.shape[0]
        observation_spec[ACTION_MASK] = Categorical(2, (*batch, actions), dtype=torch.bool, device=device)
        return observation_spec
