"""PPO from TorchRL parts: a categorical ``ProbabilisticActor``, a ``ValueOperator``, ``GAE`` and
``ClipPPOLoss`` over the env chain's index actions, learning from each on-policy collector batch."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Annotated

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import MLP, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from failsafe_nav.agents.base import Agent, adam, gradient_step
from failsafe_nav.arguments import ConfigError, at_least, non_empty, non_negative, one_of, positive, probability
from failsafe_nav.capabilities import Capabilities
from failsafe_nav.transforms.privileged import PRIVILEGED_STATE, PrivilegedState, privileged_size

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
LEARN_KEYS = (
    "observation",
    "action",
    "action_log_prob",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)


def network(config: DictConfig, inputs: int, outputs: int) -> MLP:
    """The policy's and the value's trunk: ``agent.hidden_sizes`` with ``agent.activation``."""
    return MLP(
        in_features=inputs,
        out_features=outputs,
        num_cells=list(config.hidden_sizes),
        activation_class=ACTIVATIONS[config.activation],
    )


@dataclass
class PPOConfig:
    """Clipped PPO with GAE (agents/ppo.py): learns from each on-policy batch, then drops it."""

    _target_: str = "failsafe_nav.agents.PPOAgent"
    name: str = "ppo"
    # of the policy and of the value network (the width chosen on validation episodes: docs/agents.md)
    hidden_sizes: Annotated[list[int], non_empty()] = field(default_factory=lambda: [256, 256])
    activation: Annotated[str, one_of("tanh", "relu")] = "tanh"
    gamma: Annotated[float, probability()] = 0.99
    gae_lambda: Annotated[float, probability()] = 0.95
    clip_epsilon: Annotated[float, positive()] = 0.2
    # epochs, minibatch_size and entropy_coeff chosen on validation episodes of the ground-truth task (docs/agents.md)
    epochs: Annotated[int, at_least(1)] = 10  # passes over each batch
    minibatch_size: Annotated[int, at_least(1)] = 512  # frames per gradient step (<= train.frames_per_batch)
    entropy_coeff: Annotated[float, non_negative()] = 0.003
    critic_coeff: Annotated[float, non_negative()] = 0.5
    critic_loss: Annotated[str, one_of("l2", "l1", "smooth_l1")] = "smooth_l1"
    normalize_advantage: bool = True  # per minibatch
    lr: Annotated[float, positive()] = 0.0003
    grad_clip: Annotated[float, positive()] = 0.5
    reward_scale: Annotated[float, positive()] = 0.01  # applied to the batch's rewards before GAE
    # the critic also reads the true state (transforms/privileged.py), the actor the observation alone
    asymmetric_critic: bool = False
    privileged_nearest: Annotated[int, at_least(1)] = 8  # true landmarks the asymmetric critic sees


class PPOAgent(Agent):
    """Clipped PPO (Schulman et al., 2017) with GAE (lambda ``gae_lambda``): every collector batch
    (``env.num_envs`` x ``train.frames_per_batch / env.num_envs`` steps) is learnt from for ``epochs``
    passes in shuffled minibatches of ``minibatch_size`` frames, then dropped.

    The ``actor`` samples actions while collecting (the collector's exploration type is random) and
    takes the most probable one in validation and evaluation (deterministic), so one module is both
    :attr:`actor` and :attr:`policy`.

    A loss term (:meth:`~failsafe_nav.agents.base.Agent.add_loss_term`) builds each minibatch's loss
    from :meth:`rl_loss` (the clipped objective, the critic's and the entropy terms) and
    :meth:`imitation_scores` (the actor's logits); being on-policy, the agent's RL terms then count
    on the steps its own policy drove (a teacher's step has no log-probability under it).

    With ``asymmetric_critic`` the critic reads ``privileged_state`` beside the observation (the
    true pose error, goal and nearest landmarks: :mod:`failsafe_nav.transforms.privileged`), which
    only the training chain writes; the actor, and so ``best.pt``, reads the observation alone.
    """

    config_class = PPOConfig  # the schema of its ``agent`` node (failsafe_nav.arguments.schema_of)
    capabilities = Capabilities(trains=True, on_policy=True, imitation_scores="logits")

    def __init__(self, config: DictConfig, observation_size: int, action_spec: Categorical, device):
        super().__init__(config, observation_size, action_spec, device)
        self.actor = self.policy = self.make_actor(config, observation_size, action_spec, self.device)
        privileged = [PRIVILEGED_STATE] if config.asymmetric_critic else []
        critic_inputs = observation_size + (privileged_size(config.privileged_nearest) if privileged else 0)
        self.learn_keys = (*LEARN_KEYS, *privileged, *(("next", key) for key in privileged))
        value_network = network(config, critic_inputs, 1)  # an MLP concatenates its inputs
        self.critic = ValueOperator(value_network.to(self.device), in_keys=["observation", *privileged])
        self.advantage = GAE(gamma=config.gamma, lmbda=config.gae_lambda, value_network=self.critic, average_gae=False)
        self.loss = ClipPPOLoss(
            self.actor,
            self.critic,
            clip_epsilon=config.clip_epsilon,
            entropy_coeff=config.entropy_coeff,
            critic_coeff=config.critic_coeff,
            loss_critic_type=config.critic_loss,
            normalize_advantage=config.normalize_advantage,
        )
        self.optimiser = adam(self.loss.parameters(), config.lr)

    @classmethod
    def make_actor(cls, config, observation_size, action_spec, device) -> ProbabilisticActor:
        logits = network(config, observation_size, action_spec.n)
        return ProbabilisticActor(
            TensorDictModule(logits.to(device), in_keys=["observation"], out_keys=["logits"]),
            in_keys=["logits"],
            out_keys=["action"],
            spec=action_spec,
            distribution_class=torch.distributions.Categorical,
            return_log_prob=True,
        )

    @classmethod
    def training_transforms(cls, config: DictConfig) -> list:
        return [PrivilegedState(config.privileged_nearest)] if config.asymmetric_critic else []

    def learn(self, batch: TensorDictBase, frames: int) -> dict[str, torch.Tensor]:
        """``epochs`` passes over the batch in shuffled minibatches, one gradient step each."""
        batch = batch.select(*self.learn_keys, *self.carried_keys, strict=True)
        batch.set(("next", "reward"), batch.get(("next", "reward")) * self.config.reward_scale)
        with torch.no_grad():
            self.advantage(batch)  # over the (envs, steps) batch, whoever drove: time is its last dim
        flat = batch.reshape(-1)
        totals: dict[str, list[torch.Tensor]] = defaultdict(list)
        for _ in range(self.config.epochs):
            order = torch.randperm(flat.numel(), device=flat.device)
            for index in order.split(self.config.minibatch_size):
                logs: dict[str, torch.Tensor] = {}
                loss = self.step_loss(flat[index], frames, logs)
                for key, value in logs.items():
                    totals[key].append(value)
                if loss is not None:
                    gradient_step(self.optimiser, loss, self.loss.parameters(), self.config.grad_clip)
        # entropy in nats (at most log |A|), clip_fraction: share of ratios the clip cut
        out = {key.removeprefix("loss_"): torch.stack(values).float().mean() for key, values in totals.items()}
        return {"loss": out.get("objective", out.get("imitation_loss")), **out}

    def rl_loss(self, batch: TensorDictBase, weights=None, logs=None) -> torch.Tensor:
        """The clipped objective, the critic's and the entropy terms on ``batch``; with ``weights``,
        the objective and entropy terms of each step at its weight (the critic's unweighted)."""
        self.loss.reduction = "mean" if weights is None else "none"
        losses = self.loss(batch)
        if weights is not None:
            losses = losses.set("loss_objective", (weights * losses["loss_objective"]).mean())
            losses = losses.set("loss_entropy", (weights * losses["loss_entropy"]).mean())
            losses = losses.set("loss_critic", losses["loss_critic"].mean())
        if logs is not None:
            for key in ("loss_objective", "loss_critic", "entropy", "clip_fraction"):
                logs[key] = losses[key].detach()
        return losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]

    def imitation_scores(self, batch: TensorDictBase) -> torch.Tensor:
        """The actor's logits on ``batch``'s observations (its first module writes them)."""
        return self.actor.module[0](batch.select("observation")).get("logits")

    def state_dict(self, finished: bool = False) -> dict:
        return {"loss": self.loss.state_dict(), "optimiser": self.optimiser.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimiser.load_state_dict(state["optimiser"])

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        if cfg.agent.minibatch_size > cfg.train.frames_per_batch:
            raise ConfigError(
                f"agent.minibatch_size={cfg.agent.minibatch_size} is larger than train.frames_per_batch="
                f"{cfg.train.frames_per_batch}, the on-policy batch it is drawn from: lower it or raise the batch"
            )
