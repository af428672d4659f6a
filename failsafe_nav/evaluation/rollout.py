"""One batched rollout of seeded greedy episodes, every step kept: what every evaluation figure reduces.

:func:`rollout` stacks each step's ``next`` entry into a (B, T) tensordict, as TorchRL's
``env.rollout`` does; but that steps only the rows still running once one has ended (partial steps),
while this simulator draws its state and noise for every row, so here every row steps to the end of
the last and the ended ones are masked. The figures are pure functions of it (``outcomes``,
``localisation``, ``stop_rules``); what no tensordict holds (the localiser's particles and map) is
read at each step by an observer.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from failsafe_nav.localisation.base import Localiser, raise_if_nonfinite
from failsafe_nav.pipeline import seed_env

# read by no figure and a few hundred floats per step: left out of the stacked steps
UNSTACKED = ("observation", "landmark_range", "landmark_bearing", "odometry")


class FinalMap:
    """Observer of :func:`rollout`: the localiser's own map (``means`` (B, M, 2) m, ``used`` (B, M))
    as it was when each row's episode ended; both None where the localiser keeps no map."""

    def __init__(self, localiser: Localiser):
        self.localiser = localiser
        self.means = self.used = None

    def start(self, env: TransformedEnv, td: TensorDictBase) -> None:
        self.means, self.used = self.localiser.estimated_landmarks() or (None, None)

    def step(self, now: TensorDictBase, active: torch.Tensor) -> None:
        if self.means is None:
            return
        means, used = self.localiser.estimated_landmarks()
        ended_before = ~active[:, None]
        self.means = torch.where(ended_before[..., None], self.means, means)
        self.used = torch.where(ended_before, self.used, used)


def stacked_keys(td: TensorDictBase) -> list[str]:
    return [key for key in td.keys() if key not in UNSTACKED and not isinstance(td.get(key), TensorDictBase)]


@torch.no_grad()
def rollout(env: TransformedEnv, policy, seed: int, max_steps: int, observers=()) -> TensorDictBase:
    """One seeded greedy episode per env row (``seed`` fixes the whole chain), stepped until every
    row's episode has ended or ``max_steps``. Returns a (B,) tensordict: ``reset`` (B,), the state
    each episode started from, and ``steps`` (B, T), each step's ``next`` entry (less
    :data:`UNSTACKED` and nested entries) with ``active`` (B, T) bool, the rows whose episode had not
    ended before the step, and the policy's ``no_path`` where it writes one. Each observer is called
    as ``start(env, reset_td)`` then ``step(next_td, active)`` after every step (the interface of
    :class:`~failsafe_nav.recording.trace.EpisodeTrace`)."""
    if max_steps < 1:
        raise ValueError(f"an evaluation needs at least one step, got max_steps={max_steps}")
    seed_env(env, seed)
    td = env.reset()
    if hasattr(policy, "bind"):  # a privileged (oracle) policy reads the true map of this env
        policy.bind(env)
    for observer in observers:
        observer.start(env, td)
    reset = td.select(*stacked_keys(td)).clone()
    finished = torch.zeros(env.batch_size[0], dtype=torch.bool, device=td.device)
    steps = []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(max_steps):
            td = env.step(policy(td))
            raise_if_nonfinite(env)  # evaluation reads every step anyway
            now = td["next"]
            step = now.select(*stacked_keys(now)).clone()
            step["active"] = ~finished
            if "no_path" in td.keys():
                step["no_path"] = td["no_path"].squeeze(-1).clone()
            steps.append(step)
            for observer in observers:
                observer.step(now, ~finished)
            finished = finished | now["done"].squeeze(-1)
            if bool(finished.all()):
                break
            td = step_mdp(td)
    return TensorDict({"reset": reset, "steps": torch.stack(steps, 1)}, batch_size=reset.batch_size)


def step_sum(values: torch.Tensor) -> torch.Tensor:
    """(B, T) -> (B,): the sum over steps in step order, in the values' dtype. A running total
    over the steps gives exactly this (torch's own sum and cumsum order or widen the additions and
    differ in the last bits), so the figures stay those of the committed golden runs."""
    total = torch.zeros_like(values[:, 0])
    for column in values.unbind(1):
        total = total + column
    return total


def at_end(values: torch.Tensor, ended: torch.Tensor, default: float | torch.Tensor) -> torch.Tensor:
    """The value (B, ...) of ``values`` (B, T, ...) at the step where ``ended`` (B, T, at most one
    True per row) holds; ``default`` in rows where it never does."""
    index = ended.long().argmax(1)
    picked = values[torch.arange(len(values), device=values.device), index]
    any_end = ended.any(1).reshape(-1, *([1] * (picked.dim() - 1)))
    return torch.where(any_end, picked, default)
