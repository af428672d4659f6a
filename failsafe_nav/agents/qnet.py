"""The paper's Q-network (Fig. 5) and its dueling variant."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def mlp(sizes: Sequence[int]) -> nn.Sequential:
    """Linear layers with ReLU between them and a linear output."""
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(fan_in, fan_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class QNetwork(nn.Module):
    """Observation (..., ``observation_size``) -> action values (..., ``num_actions``).

    Default: 74 -> 512 -> 512 -> |A| with ReLU and a linear output, as in the paper. With
    ``dueling``, the trunk feeds a value head and an advantage head combined as
    ``V + A - mean(A)`` (Wang et al., 2016).
    """

    def __init__(
        self, observation_size: int, num_actions: int, hidden_sizes: Sequence[int] = (512, 512), dueling: bool = False
    ):
        super().__init__()
        hidden = list(hidden_sizes)
        self.dueling = dueling
        if dueling:
            self.trunk = nn.Sequential(mlp([observation_size, *hidden]), nn.ReLU())
            self.value = nn.Linear(hidden[-1], 1)
            self.advantage = nn.Linear(hidden[-1], num_actions)
        else:
            self.net = mlp([observation_size, *hidden, num_actions])

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if not self.dueling:
            return self.net(observation)
        features = self.trunk(observation)
        advantage = self.advantage(features)
        return self.value(features) + advantage - advantage.mean(-1, keepdim=True)
