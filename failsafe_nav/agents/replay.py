"""A replay buffer's content as a checkpoint holds it: transitions packed so that a next
observation that is some stored frame's observation is kept once."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import TensorDictReplayBuffer

NEXT_OBSERVATION = ("next", "observation")


def row_hashes(rows: torch.Tensor) -> torch.Tensor:
    """A 64-bit hash of each float32 row of ``rows`` (N, D) from its bit pattern (int64 arithmetic
    wraps; a collision costs nothing, every match is verified)."""
    bits = rows.contiguous().view(torch.int32).to(torch.int64)
    weights = torch.arange(1, rows.shape[-1] + 1, dtype=torch.int64, device=rows.device) * 0x9E3779B1 + 0x7F4A7C15
    return (bits * weights).sum(-1)


def encode_next_observations(observation: torch.Tensor, next_observation: torch.Tensor):
    """``(index, extra)`` with ``next_observation[i]`` equal bit for bit to ``observation[index[i]]``
    where ``index[i] >= 0``, else stored as ``extra[-1 - index[i]]``.

    A next observation is almost always some stored frame's observation (the following step's, the
    one n steps on, the next batch's first); only episode ends (terminal observations) and the newest
    steps need a row of their own. Matching is by value, so it makes no assumption about the layout.
    """
    keys = row_hashes(observation)
    order = torch.argsort(keys)
    position = torch.searchsorted(keys[order], row_hashes(next_observation)).clamp(max=len(order) - 1)
    candidate = order[position]
    same = (observation[candidate].view(torch.int32) == next_observation.view(torch.int32)).all(-1)
    index = torch.where(same, candidate, -1)
    missing = torch.nonzero(~same).squeeze(-1)
    # the n transitions before an episode's end share its terminal observation: one row for all
    rows, inverse = torch.unique(next_observation[missing].view(torch.int32), dim=0, return_inverse=True)
    index[missing] = -1 - inverse
    return index.to(torch.int32), rows.view(torch.float32)


def decode_next_observations(observation: torch.Tensor, index: torch.Tensor, extra: torch.Tensor) -> torch.Tensor:
    index = index.to(torch.int64)
    stored = index >= 0
    out = torch.empty_like(observation)
    out[stored] = observation[index[stored]]
    out[~stored] = extra[-1 - index[~stored]]
    return out


def pack_transitions(data: TensorDictBase) -> dict:
    """``data`` (N transitions) with each next observation stored as a reference where it repeats a
    stored observation (see :func:`encode_next_observations`): about half the bytes, exactly."""
    index, extra = encode_next_observations(data.get("observation"), data.get(NEXT_OBSERVATION))
    return {
        "transitions": data.exclude(NEXT_OBSERVATION).clone(),
        "next_observation_index": index,
        "next_observation_extra": extra,
    }


def unpack_transitions(packed: dict) -> TensorDictBase:
    data = packed["transitions"].clone()
    observation = data.get("observation")
    data.set(
        NEXT_OBSERVATION,
        decode_next_observations(observation, packed["next_observation_index"], packed["next_observation_extra"]),
    )
    return data


def replay_state(buffer: TensorDictReplayBuffer) -> dict:
    """The filled part of the buffer (packed, :func:`pack_transitions`) and its writer's state (write
    position and count, through the writer's own ``state_dict``); not the unfilled capacity."""
    size = len(buffer)
    return {"data": pack_transitions(buffer.storage[:size]) if size else None, "writer": buffer.writer.state_dict()}


def load_replay_state(buffer: TensorDictReplayBuffer, state: dict) -> None:
    if state["data"] is not None:
        buffer.extend(unpack_transitions(state["data"]))
    buffer.writer.load_state_dict(state["writer"])
