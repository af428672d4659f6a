"""The paper's Q-network (Fig. 5) and its dueling variant, built from ``torchrl.modules.MLP``."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torchrl.modules import MLP


class DuelingHead(nn.Module):
    """Features (..., F) -> action values ``V + A - mean(A)`` (..., ``num_actions``) (Wang et al.,
    2016). TorchRL ships a dueling network for CNN trunks only (``DuelingCnnDQNet``)."""

    def __init__(self, in_features: int, num_actions: int):
        super().__init__()
        self.value = nn.Linear(in_features, 1)
        self.advantage = nn.Linear(in_features, num_actions)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        advantage = self.advantage(features)
        return self.value(features) + advantage - advantage.mean(-1, keepdim=True)


class QNetwork(nn.Module):
    """Observation (..., ``observation_size``) -> action values (..., ``num_actions``).

    Default: 74 -> 512 -> 512 -> |A| with ReLU and a linear output, as in the paper. With
    ``dueling``, the trunk (ReLU after every layer) feeds a :class:`DuelingHead`.
    """

    def __init__(
        self, observation_size: int, num_actions: int, hidden_sizes: Sequence[int] = (512, 512), dueling: bool = False
    ):
        super().__init__()
        hidden = list(hidden_sizes)
        self.dueling = dueling
        if dueling:
            self.trunk = MLP(
                in_features=observation_size,
                out_features=hidden[-1],
                num_cells=hidden[:-1],
                activation_class=nn.ReLU,
                activate_last_layer=True,
            )
            self.head = DuelingHead(hidden[-1], num_actions)
        else:
            self.net = MLP(
                in_features=observation_size, out_features=num_actions, num_cells=hidden, activation_class=nn.ReLU
            )

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if not self.dueling:
            return self.net(observation)
        return self.head(self.trunk(observation))
