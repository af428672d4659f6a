"""DQN from TorchRL parts: QValueActor, EGreedyModule, DQNLoss, a target updater, a replay buffer
and n-step returns (MultiStep), as in the paper (double DQN and the dueling head are options)."""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.data import Categorical, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.postprocs import MultiStep
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater, distance_loss

from failsafe_nav.agents.base import ADAM_KERNELS, Agent, adam, gradient_step, whole_batches
from failsafe_nav.agents.qnet import QNetwork
from failsafe_nav.agents.replay import load_replay_state, replay_state
from failsafe_nav.arguments import ConfigError, at_least, non_empty, non_negative, one_of, positive, probability
from failsafe_nav.capabilities import Capabilities
from failsafe_nav.transforms.action_mask import ACTION_MASK, ActionMask
from failsafe_nav.transforms.binning import env_observation_size

log = logging.getLogger(__name__)

REPLAY_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)


def n_step_transitions(data: TensorDictBase, multi_step: MultiStep, keys=REPLAY_KEYS) -> TensorDictBase:
    """n-step transitions of a (B, T) collector batch, with the terminal flags of the step each
    one now ends at.

    TorchRL's MultiStep sums the rewards and shifts ``next`` by ``steps_to_next_obs``, but it
    leaves ``next.done`` and ``next.terminated`` in place, so the up to n - 1 transitions before a
    terminal step would bootstrap from a terminal state. We gather those flags from the shifted
    step as well.
    """
    out = multi_step(data.select(*keys, ("collector", "mask"), strict=False))
    last = torch.arange(data.shape[-1], device=data.device) + out.get("steps_to_next_obs") - 1
    for key in ("done", "terminated"):
        out.set(("next", key), data.get(("next", key)).gather(-2, last[..., None]))
    return out


class EpsilonGreedy(EGreedyModule):
    """TorchRL's EGreedyModule with its epsilon decay taken in NumPy float32 scalars.

    ``EGreedyModule.step(frames)`` runs its recurrence ``eps = max(eps_end, eps - delta)`` as one
    tensor operation per frame, also after eps reached eps_end: about 27 us a frame, 11 s of a
    400k-frame run. The same float32 recurrence on NumPy scalars, stopped once eps is at eps_end,
    gives the same epsilon bit for bit (tests/test_agents.py), where a closed form would round
    differently and change which actions are random."""

    def step(self, frames: int = 1) -> None:
        eps, end = np.float32(self.eps.item()), np.float32(self.eps_end.item())
        delta = (np.float32(self.eps_init.item()) - end) / np.float32(self.annealing_num_steps)
        for _ in range(frames):
            if eps <= end:  # annealed: every further step is a no-op
                break
            eps = max(end, np.float32(eps - delta))
        self.eps.data.fill_(float(eps))


class ForeachSoftUpdate(SoftUpdate):
    """TorchRL's SoftUpdate, ``target <- target + (1 - eps) * (source - target)``, as one
    multi-tensor ``lerp_`` over every parameter: the same kernel per tensor, so the same numbers
    bit for bit (tests/test_agents.py), in 0.06 against 0.44 ms a gradient step at the paper's
    network (SoftUpdate walks its tensordicts key by key on every step)."""

    def __init__(self, loss_module, *, tau: float):
        super().__init__(loss_module, tau=tau)
        # SoftUpdate holds the loss's tensors from its init_() on (the optimiser and load_state_dict
        # update them in place, the same objects), so they are looked up once
        keys = list(self._sources.keys(True, True))
        self._source_tensors = [self._sources.get(key).data for key in keys]
        self._target_tensors = [self._targets.get(("target_" + key[0], *key[1:])).data for key in keys]

    def step(self) -> None:
        torch._foreach_lerp_(self._target_tensors, self._source_tensors, 1 - self.eps)


def mask_key(agent_cfg: DictConfig) -> str | None:
    """The key of the safety mask the agent's policy reads (``agent.action_mask``), or None."""
    return ACTION_MASK if agent_cfg.get("action_mask", False) else None


def make_actor(agent_cfg: DictConfig, observation_size: int, action_spec: Categorical, device=None) -> QValueActor:
    """Greedy Q-value actor over ``observation`` (and ``action_mask`` with ``agent.action_mask``);
    ``action_spec`` unbatched."""
    network = QNetwork(observation_size, action_spec.n, agent_cfg.hidden_sizes, agent_cfg.dueling)
    return QValueActor(
        network.to(device), in_keys=["observation"], spec=action_spec, action_mask_key=mask_key(agent_cfg)
    )


@dataclass
class QLearningConfig:
    """What DQN and its recurrent variant share: targets, exploration, replay and updates."""

    double_dqn: bool = True
    gamma: Annotated[float, probability()] = 0.99
    lr: Annotated[float, positive()] = 0.0001
    batch_size: Annotated[int, at_least(1)] = 128
    buffer_size: Annotated[int, at_least(1)] = 1000000
    loss_function: Annotated[str, one_of("l2", "l1", "smooth_l1")] = "smooth_l1"
    target_update: Annotated[str, one_of("soft", "hard")] = "soft"
    tau: Annotated[float, probability()] = 0.005  # soft update rate
    hard_update_interval: Annotated[int, at_least(1)] = 1000  # gradient steps
    eps_init: Annotated[float, probability()] = 1.0
    eps_end: Annotated[float, probability()] = 0.05
    eps_anneal_frames: Annotated[int, at_least(1)] = 250000
    grad_clip: Annotated[float, positive()] = 10.0
    # torch's Adam kernel: fused (the default since 2026-12-25) or foreach, which the runs before it
    # took (bit for bit their figures; resuming one of them keeps it: training/resume.py)
    adam: Annotated[str, one_of(*ADAM_KERNELS)] = "fused"
    reward_scale: Annotated[float, positive()] = 0.01  # applied to sampled rewards before the loss
    init_random_frames: Annotated[int, at_least(0)] = 10000  # uniformly random actions before learning starts
    # gradient steps per collector batch: 32 per 1024 frames, the paper's one update per 32 frames
    updates_per_batch: Annotated[int, at_least(0)] = 32
    checkpoint_replay_buffer: bool = True  # latest.pt holds the replay buffer while training: resume loses nothing
    # a finished run's latest.pt keeps it too (hundreds of MB; then training it longer stays exact)
    keep_replay_buffer: bool = False


@dataclass
class DQNConfig(QLearningConfig):
    """The paper's DQN (agents/dqn.py): double DQN, n-step returns, an epsilon-greedy policy."""

    _target_: str = "failsafe_nav.agents.DQNAgent"
    name: str = "dqn"
    hidden_sizes: Annotated[list[int], non_empty()] = field(default_factory=lambda: [512, 512])
    dueling: bool = False
    n_steps: Annotated[int, at_least(1)] = 3  # n-step returns (TorchRL MultiStep); 1 = plain DQN
    # a safety lever (issue 40), not the paper's: forbid, for acting and exploring alike, the actions
    # whose step ends, or after which both circles at the sharpest turn come, within landmark_radius
    # + robot_radius + action_mask_margin m of a landmark the robot sees (transforms/action_mask.py)
    action_mask: bool = False
    action_mask_margin: Annotated[float, non_negative()] = 0.25  # m: one step, beyond the noise


class DQNAgent(Agent):
    """The paper's agent: a greedy ``actor``, an epsilon-greedy ``policy``, a replay buffer filled
    with n-step transitions of each batch, and ``updates_per_batch`` gradient steps per batch once
    ``init_random_frames`` frames (collected uniformly at random) are in.

    A loss term (:meth:`~failsafe_nav.agents.base.Agent.add_loss_term`) builds each gradient step's
    loss from :meth:`rl_loss` (the TD loss) and :meth:`imitation_scores` (the Q-values); the replay
    buffer then also holds the keys it reads with every transition."""

    config_class = DQNConfig  # the schema of its ``agent`` node (failsafe_nav.arguments.schema_of)
    capabilities = Capabilities(trains=True, imitation_scores="action_value")

    def __init__(self, config: DictConfig, observation_size: int, action_spec: Categorical, device):
        super().__init__(config, observation_size, action_spec, device)
        self.actor = self.make_actor(config, observation_size, action_spec, self.device)
        self.exploration = EpsilonGreedy(
            action_spec,
            eps_init=config.eps_init,
            eps_end=config.eps_end,
            annealing_num_steps=config.eps_anneal_frames,
            action_mask_key=mask_key(config),
            device=self.device,
        )
        self.policy = TensorDictSequential(self.actor, self.exploration)
        self.loss = DQNLoss(
            self.actor,
            loss_function=config.loss_function,
            delay_value=True,
            double_dqn=config.double_dqn,
            action_space=action_spec,
        )
        self.loss.make_value_estimator(gamma=config.gamma)
        if config.target_update == "soft":
            self.target_updater: TargetNetUpdater = ForeachSoftUpdate(self.loss, tau=config.tau)
        else:
            self.target_updater = HardUpdate(self.loss, value_network_update_interval=config.hard_update_interval)
        self.optimiser = adam(self.loss.parameters(), config.lr, config.adam)
        self.buffer = self._make_buffer(config)
        n_steps = config.get("n_steps", 1)
        self.multi_step = MultiStep(gamma=config.gamma, n_steps=n_steps).to(self.device) if n_steps > 1 else None
        self.replay_keys = REPLAY_KEYS + (("steps_to_next_obs",) if self.multi_step is not None else ())

    def _make_buffer(self, config: DictConfig) -> TensorDictReplayBuffer:
        # no batch size of its own: samples() names it (a constructor's size would warn at each call)
        return TensorDictReplayBuffer(storage=LazyTensorStorage(config.buffer_size, device=self.device))

    @classmethod
    def make_actor(cls, config, observation_size, action_spec, device) -> QValueActor:
        return make_actor(config, observation_size, action_spec, device)

    @classmethod
    def env_transforms(cls, config: DictConfig) -> list:
        return [ActionMask(config.action_mask_margin)] if mask_key(config) else []

    @property
    def stored_keys(self) -> tuple:
        """What the replay buffer keeps of each transition: :data:`REPLAY_KEYS`, the n-step count and
        the keys a loss term reads."""
        return (*self.replay_keys, *self.carried_keys)

    def rl_loss(self, batch: TensorDictBase, weights=None, logs=None) -> torch.Tensor:
        """The TD loss of a sampled ``batch``: its mean, or the mean of ``weights`` times each
        transition's."""
        if weights is None:
            return self.td_loss(batch).mean()
        return (weights * self.td_loss(batch)).mean()

    def imitation_scores(self, batch: TensorDictBase) -> torch.Tensor:
        """The online Q-values of the sampled states (a recurrent actor unrolls its sequences)."""
        return self.actor(batch.select(*self.actor.in_keys, strict=False)).get("action_value")

    def td_loss(self, batch: TensorDictBase) -> torch.Tensor:
        """The TD loss of each transition of a sampled ``batch``.

        The same numbers as ``self.loss(batch)["loss"]`` (TorchRL's DQNLoss, whose parameters and
        target parameters it uses), bit for bit (tests/test_agents.py), in 25% less time per gradient
        step at the paper's sizes on two threads: DQNLoss clones the batch, runs QValueModule's argmax
        and one-hot on every forward and wraps the target in a value estimator, which at 128 x 74
        inputs costs about a third as much as the three matrix products (docs/performance.md)."""
        network = self.actor.module[0].module  # QValueActor -> TensorDictModule -> QNetwork
        action_value = network(batch.get("observation"))
        chosen = action_value.gather(-1, batch.get("action").unsqueeze(-1))
        with torch.no_grad():
            next_observation = batch.get(("next", "observation"))
            next_values = self.target_network(next_observation)
            # double DQN: the online network picks the action the target values; else the target's best
            picker = network(next_observation) if self.config.double_dqn else next_values
            next_value = next_values.gather(-1, picker.argmax(-1, keepdim=True))
            reward = batch.get(("next", "reward"))
            gamma = self.loss.value_estimator.gamma
            if "steps_to_next_obs" in batch.keys():  # n-step transitions: gamma ** n (as TD0Estimator)
                gamma = gamma ** batch.get("steps_to_next_obs").view_as(reward)
            not_terminated = (~batch.get(("next", "terminated"))).int()
            target = reward + gamma * not_terminated * next_value
        return distance_loss(chosen.squeeze(-1), target.squeeze(-1), self.config.loss_function)

    @property
    def target_network(self) -> torch.nn.Module:
        """A copy of the Q-network that computes with DQNLoss's target parameters themselves (the
        same tensors, which the target updater and ``load_state_dict`` change in place): what
        ``target_value_network_params.to_module(...)`` gives for the length of one call, without
        swapping the parameters in and out on every gradient step (0.19 ms of about 7)."""
        if getattr(self, "_target_network", None) is None:
            network = copy.deepcopy(self.actor.module[0].module)
            self.loss.target_value_network_params.get(("module", "0", "module")).to_module(network)
            self._target_network = network
        return self._target_network

    def collector_kwargs(self, frames: int, frames_per_batch: int) -> dict:
        random_frames = whole_batches(self.config.init_random_frames, frames_per_batch)
        return {"init_random_frames": max(random_frames - frames, 0)}

    def update(self, batch: TensorDictBase, frames: int) -> dict[str, torch.Tensor]:
        """One gradient step on a sampled ``batch``: the TD loss, or the loss term's loss built on it
        (:meth:`~failsafe_nav.agents.base.Agent.step_loss`); then the target network follows."""
        out = {}
        loss = self.step_loss(batch, frames, out)
        if loss is None:
            return {}
        grad_norm = gradient_step(self.optimiser, loss, self.loss.parameters(), self.config.grad_clip)
        self.target_updater.step()
        return {"loss": loss.detach(), "grad_norm": grad_norm.detach(), **{k: v.detach() for k, v in out.items()}}

    def store(self, batch: TensorDictBase) -> None:
        """Put a (B, T) collector batch into the replay buffer as (n-step) transitions."""
        if self.multi_step is not None:
            # n-step targets within the batch; steps_to_next_obs tells the loss gamma ** n
            batch = n_step_transitions(batch, self.multi_step, self.stored_keys)
        self.buffer.extend(batch.reshape(-1).select(*self.stored_keys))

    def learn(self, batch: TensorDictBase, frames: int) -> dict[str, torch.Tensor]:
        self.store(batch)
        self.exploration.step(batch.numel())
        steps = []
        if frames >= self.config.init_random_frames:
            steps = [self.update(sample, frames) for sample in self.samples(self.config.updates_per_batch)]
        steps = [step for step in steps if step]
        logged = [key for key in (steps[0] if steps else ()) if key != "grad_norm"]
        return {key: torch.stack([s[key] for s in steps]).mean() for key in logged}

    def samples(self, count: int) -> list[TensorDictBase]:
        """``count`` replay samples of ``batch_size`` for this batch's gradient steps, rewards scaled
        by ``reward_scale``: drawn at once, as one index draw of ``count * batch_size`` and one
        gather, then split. The buffer's uniform sampler draws its indices with one ``randint``,
        which on the CPU gives the same stream in one call as in ``count`` calls, so these are the
        samples of ``count`` draws bit for bit (tests/test_agents.py; nothing between the gradient
        steps draws from the generator), in 0.06 against 0.22 ms a sample at 128 of 400k rows."""
        if count == 0:
            return []
        drawn = self.buffer.sample(batch_size=count * self.config.batch_size)
        drawn.set(("next", "reward"), drawn.get(("next", "reward")) * self.config.reward_scale)
        return list(drawn.split(self.config.batch_size))

    def scalars(self) -> dict[str, float]:
        return {"epsilon": float(self.exploration.eps)}

    def _state_of_buffer(self) -> dict:
        return replay_state(self.buffer)

    def _load_buffer(self, state: dict) -> None:
        load_replay_state(self.buffer, state)

    def state_dict(self, finished: bool = False) -> dict:
        return {
            "loss": self.loss.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "exploration": self.exploration.state_dict(),
            "replay": self._state_of_buffer() if self._keeps_replay(finished) else None,
        }

    def _keeps_replay(self, finished: bool) -> bool:
        # a finished run keeps its buffer only with keep_replay_buffer (to train it longer, exactly)
        return self.config.checkpoint_replay_buffer and (not finished or self.config.keep_replay_buffer)

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.exploration.load_state_dict(state["exploration"])
        if state.get("replay") is not None:
            self._load_buffer(state["replay"])
        elif self.continues_training:
            log.warning(
                "the checkpoint holds no replay buffer (agent.keep_replay_buffer / agent.checkpoint_replay_buffer "
                "were false): the continued run refills it, so it is not the run an uninterrupted one would be"
            )

    @classmethod
    def memory_parts(cls, cfg: DictConfig, carried_bytes: int = 0):
        obs = env_observation_size(cfg.env)
        # observation and next observation (float32), action and steps_to_next_obs (int64), reward,
        # flags, and the keys a loss term has it carry
        frame = 2 * 4 * obs + 8 + 8 + 4 + 2 + carried_bytes
        size = cfg.agent.buffer_size
        return [("replay buffer", size * frame, f"agent.buffer_size={size}")]

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        if cfg.agent.eps_end > cfg.agent.eps_init:
            raise ConfigError(f"agent.eps_end={cfg.agent.eps_end} is greater than agent.eps_init={cfg.agent.eps_init}")
