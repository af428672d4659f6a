"""Everything a run needs to continue exactly: runtime state of the env chain, RNGs, replay buffer.

Modules list the attributes that make up their runtime state in ``RUNTIME_STATE``; tensors,
tensordicts, dicts of tensors and generators are copied, plain values kept as they are.
"""

from __future__ import annotations

import random

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import TensorDictReplayBuffer
from torchrl.envs import TransformedEnv


def _copy(value):
    if isinstance(value, torch.Generator):
        return {"generator_state": value.get_state()}
    if isinstance(value, (torch.Tensor, TensorDictBase)):
        return value.clone()
    if isinstance(value, dict):
        return {key: _copy(item) for key, item in value.items()}
    return value


def capture(obj) -> dict:
    """Copies of ``obj``'s ``RUNTIME_STATE`` attributes."""
    return {name: _copy(getattr(obj, name)) for name in obj.RUNTIME_STATE}


def _to(value, device):
    if isinstance(value, (torch.Tensor, TensorDictBase)):
        return value.to(device)
    if isinstance(value, dict):
        return {key: _to(item, device) for key, item in value.items()}
    return value


def restore(obj, state: dict, device: torch.device | None = None) -> None:
    """Put ``state`` (from :func:`capture`, possibly loaded on the CPU) back, on ``device``."""
    for name, value in state.items():
        if isinstance(value, dict) and "generator_state" in value:
            getattr(obj, name).set_state(value["generator_state"])
        else:
            setattr(obj, name, _copy(_to(value, device)) if device is not None else _copy(value))


def env_state(env: TransformedEnv) -> dict:
    """Runtime state of the simulator and of every transform that keeps one."""
    return {
        "base": capture(env.base_env),
        "transforms": {i: capture(t) for i, t in enumerate(env.transform) if hasattr(t, "RUNTIME_STATE")},
    }


def load_env_state(env: TransformedEnv, state: dict) -> None:
    restore(env.base_env, state["base"], env.device)
    transforms = list(env.transform)
    for index, transform_state in state["transforms"].items():
        restore(transforms[int(index)], transform_state, env.device)


def rng_state() -> dict:
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None
    return {"torch": torch.get_rng_state(), "cuda": cuda, "numpy": np.random.get_state(), "python": random.getstate()}


def load_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    if state.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def replay_state(buffer: TensorDictReplayBuffer) -> dict:
    """The filled part of the buffer and its write position (not the unfilled capacity)."""
    size = len(buffer)
    return {
        "data": buffer.storage[:size].clone() if size else None,
        "cursor": buffer._writer._cursor,
        "write_count": buffer._writer._write_count,
    }


def load_replay_state(buffer: TensorDictReplayBuffer, state: dict) -> None:
    if state["data"] is not None:
        buffer.extend(state["data"])
    buffer._writer._cursor = state["cursor"]
    buffer._writer._write_count = state["write_count"]
