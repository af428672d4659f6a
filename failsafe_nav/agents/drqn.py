"""Recurrent DQN (DRQN, Hausknecht & Stone, 2015) from TorchRL parts: an LSTM or GRU between an
encoder and the Q head (``LSTMModule``/``GRUModule``), its hidden state carried through the env
chain by a tensordict primer and reset at every episode start by ``InitTracker``, and trained on
sequences of the replay buffer with the hidden state stored at their first step (R2D2's
"stored state")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import InitTracker
from torchrl.modules import MLP, GRUModule, LSTMModule, QValueModule, set_recurrent_mode

from failsafe_nav.agents.dqn import DQNAgent, QLearningConfig
from failsafe_nav.arguments import ConfigError, at_least, one_of
from failsafe_nav.transforms.binning import env_observation_size

CELLS = {"lstm": LSTMModule, "gru": GRUModule}


def recurrent_cell(config: DictConfig, device=None):
    """The LSTM/GRU module over the encoder's ``embedding``; its recurrent state keys are TorchRL's
    defaults (``recurrent_state_h``/``_c`` for the LSTM, ``recurrent_state`` for the GRU)."""
    size = config.hidden_size
    return CELLS[config.cell](input_size=size, hidden_size=size, in_key="embedding", out_key="memory", device=device)


@dataclass
class DRQNConfig(QLearningConfig):
    """Recurrent DQN (agents/drqn.py): encoder -> LSTM/GRU -> Q head, trained on stored sequences."""

    _target_: str = "failsafe_nav.agents.DRQNAgent"
    name: str = "drqn"
    hidden_size: Annotated[int, at_least(1)] = 256  # encoder, cell and head width
    cell: Annotated[str, one_of("lstm", "gru")] = "lstm"
    sequence_length: Annotated[int, at_least(1)] = 16  # steps per stored sequence (<= env.max_steps)
    batch_size: Annotated[int, at_least(1)] = 32  # sequences per gradient step
    buffer_size: Annotated[int, at_least(1)] = 200000  # steps


class DRQNAgent(DQNAgent):
    """DQN over a recurrent Q-network. Each collector batch (envs x steps) is cut into sequences of
    ``sequence_length`` steps per env, stored with the recurrent state they started from; a gradient
    step unrolls the network over ``batch_size`` sampled sequences (``set_recurrent_mode``), with the
    state reset wherever an episode starts inside one (``is_init``). One-step targets: the TorchRL
    DQN loss, double DQN and the target network as in :class:`DQNAgent`; with a loss term, the keys
    it reads are stored in the sequences and its scores are the unrolled Q-values."""

    config_class = DRQNConfig  # the schema of its ``agent`` node (failsafe_nav.arguments.schema_of)

    def _make_buffer(self, config: DictConfig) -> TensorDictReplayBuffer:
        sequences = max(config.buffer_size // config.sequence_length, 1)
        return TensorDictReplayBuffer(storage=LazyTensorStorage(sequences, device=self.device))  # samples() sizes

    @classmethod
    def make_actor(cls, config, observation_size, action_spec, device) -> TensorDictSequential:
        size = config.hidden_size
        encoder = MLP(
            in_features=observation_size, out_features=size, num_cells=[size], activation_class=nn.ReLU,
            activate_last_layer=True,
        )  # fmt: skip
        head = MLP(in_features=size, out_features=action_spec.n, num_cells=[size], activation_class=nn.ReLU)
        return TensorDictSequential(
            TensorDictModule(encoder.to(device), in_keys=["observation"], out_keys=["embedding"]),
            recurrent_cell(config, device),
            TensorDictModule(head.to(device), in_keys=["memory"], out_keys=["action_value"]),
            QValueModule(spec=action_spec),
        )

    @classmethod
    def env_transforms(cls, config: DictConfig) -> list:
        # InitTracker marks episode starts (the cell resets there); the primer adds the zero state at reset
        return [InitTracker(), recurrent_cell(config).make_tensordict_primer()]

    @property
    def sequence_keys(self) -> list:
        states = [key for key in self.actor[1].in_keys if isinstance(key, str) and key.startswith("recurrent_state")]
        step = ["observation", "action", "is_init", *states, *self.carried_keys]
        return [*step, *(("next", key) for key in (*step[:1], "reward", "done", "terminated", "is_init", *states))]

    def store(self, batch: TensorDictBase) -> None:
        envs, steps = batch.shape
        length = self.config.sequence_length
        sequences = batch.select(*self.sequence_keys).reshape(envs, steps // length, length).reshape(-1, length)
        # the target network unrolls the sequence of next observations from the state after the first
        # step; it must restart where an episode starts inside the sequence, which the collector marks
        # on the root step (is_init) only: next step t restarts where step t + 1 begins an episode
        starts = sequences.get("is_init")
        sequences.set(("next", "is_init"), torch.cat([starts[:, 1:], torch.zeros_like(starts[:, :1])], 1))
        self.buffer.extend(sequences)

    def rl_loss(self, batch: TensorDictBase, weights=None, logs=None) -> torch.Tensor:
        # TorchRL's DQNLoss unrolls the recurrent actor over each sequence (recurrent mode); with
        # weights, one loss per step of each sequence
        self.loss.reduction = "mean" if weights is None else "none"
        loss = self.loss(batch)["loss"]
        return loss if weights is None else (weights * loss).mean()

    def update(self, batch: TensorDictBase, frames: int) -> dict[str, torch.Tensor]:
        with set_recurrent_mode(True):
            return super().update(batch, frames)

    def _state_of_buffer(self) -> dict:
        size = len(self.buffer)
        return {"data": self.buffer.storage[:size].clone() if size else None, "writer": self.buffer.writer.state_dict()}

    def _load_buffer(self, state: dict) -> None:
        if state["data"] is not None:
            self.buffer.extend(state["data"])
        self.buffer.writer.load_state_dict(state["writer"])

    @classmethod
    def memory_parts(cls, cfg: DictConfig, carried_bytes: int = 0):
        obs = env_observation_size(cfg.env)
        states = (2 if cfg.agent.cell == "lstm" else 1) * cfg.agent.hidden_size
        # per step: observation and next (float32), the recurrent state and next's, action, reward, flags
        step = 4 * (2 * obs + 2 * states) + 8 + 4 + 4 + carried_bytes  # and a loss term's keys
        size = cfg.agent.buffer_size
        return [("replay buffer", size * step, f"agent.buffer_size={size} steps")]

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        super().check_config(cfg)
        length, steps = cfg.agent.sequence_length, cfg.train.frames_per_batch // cfg.env.num_envs
        if length > cfg.env.max_steps:
            raise ConfigError(
                f"agent.sequence_length={length} is longer than env.max_steps={cfg.env.max_steps}: "
                "no episode holds a sequence that long"
            )
        if steps % length:
            raise ConfigError(
                f"agent.sequence_length={length} does not divide the {steps} steps per env of a batch "
                f"(train.frames_per_batch={cfg.train.frames_per_batch} / env.num_envs={cfg.env.num_envs})"
            )
