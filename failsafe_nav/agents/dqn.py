"""Assembling a DQN agent from TorchRL parts: QValueActor, EGreedyModule, DQNLoss, target updater."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictSequential
from torchrl.data import Categorical
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater

from failsafe_nav.agents.qnet import QNetwork


def make_actor(agent_cfg: DictConfig, observation_size: int, action_spec: Categorical, device=None) -> QValueActor:
    """Greedy Q-value actor over ``observation``; ``action_spec`` unbatched."""
    network = QNetwork(observation_size, action_spec.n, agent_cfg.hidden_sizes, agent_cfg.dueling)
    return QValueActor(network.to(device), in_keys=["observation"], spec=action_spec)


@dataclass
class DQNAgent:
    """Everything training needs: the greedy ``actor``, the exploring ``policy``, the ``loss``
    (with its target network), the ``target_updater``, the ``optimiser`` and ``exploration``."""

    actor: QValueActor
    policy: TensorDictSequential
    exploration: EGreedyModule
    loss: DQNLoss
    target_updater: TargetNetUpdater
    optimiser: torch.optim.Optimizer
    grad_clip: float

    def update(self, batch) -> dict[str, float]:
        """One gradient step on ``batch``; returns the loss as a tensor-free dict."""
        losses = self.loss(batch)
        loss = losses["loss"]
        self.optimiser.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.grad_clip)
        self.optimiser.step()
        self.target_updater.step()
        return {"loss": loss.detach(), "grad_norm": grad_norm.detach()}

    def state_dict(self) -> dict:
        return {
            "loss": self.loss.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "exploration": self.exploration.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.exploration.load_state_dict(state["exploration"])


def make_dqn(agent_cfg: DictConfig, observation_size: int, action_spec: Categorical, device=None) -> DQNAgent:
    actor = make_actor(agent_cfg, observation_size, action_spec, device)
    exploration = EGreedyModule(
        action_spec,
        eps_init=agent_cfg.eps_init,
        eps_end=agent_cfg.eps_end,
        annealing_num_steps=agent_cfg.eps_anneal_frames,
        device=device,
    )
    policy = TensorDictSequential(actor, exploration)
    loss = DQNLoss(
        actor,
        loss_function=agent_cfg.loss_function,
        delay_value=True,
        double_dqn=agent_cfg.double_dqn,
        action_space=action_spec,
    )
    loss.make_value_estimator(gamma=agent_cfg.gamma)
    if agent_cfg.target_update == "soft":
        target_updater: TargetNetUpdater = SoftUpdate(loss, tau=agent_cfg.tau)
    else:
        target_updater = HardUpdate(loss, value_network_update_interval=agent_cfg.hard_update_interval)
    optimiser = torch.optim.Adam(loss.parameters(), lr=agent_cfg.lr)
    return DQNAgent(actor, policy, exploration, loss, target_updater, optimiser, agent_cfg.grad_clip)
