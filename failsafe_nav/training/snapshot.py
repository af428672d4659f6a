"""The runtime state of the env chain that a run needs to continue exactly (DQN's replay buffer is
packed by ``agents/replay.py``).

Modules list the attributes that make up their runtime state in ``RUNTIME_STATE``; tensors,
tensordicts, dicts of tensors and generators are copied, plain values kept as they are.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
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
