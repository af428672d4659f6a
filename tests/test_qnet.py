"""The Q-network from torchrl.modules.MLP: the paper's architecture, and the same numbers as the
hand-written layers it replaced (same parameter names, so checkpoints still load)."""

import pytest
import torch
from torch import nn

from failsafe_nav.agents import QNetwork


def hand_written(observation_size, num_actions, hidden, dueling):
    """The network as it was written before torchrl.modules.MLP: Linear/ReLU stacks."""

    def stack(sizes, activate_last):
        layers = []
        for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            layers.append(nn.Linear(fan_in, fan_out))
            if activate_last or i < len(sizes) - 2:
                layers.append(nn.ReLU())
        return nn.Sequential(*layers)

    if not dueling:
        return stack([observation_size, *hidden, num_actions], False), None, None
    return stack([observation_size, *hidden], True), nn.Linear(hidden[-1], 1), nn.Linear(hidden[-1], num_actions)


@pytest.mark.parametrize("dueling", [False, True])
def test_same_architecture_and_same_numbers_as_the_hand_written_layers(dueling):
    torch.manual_seed(3)
    network = QNetwork(74, 5, (512, 512), dueling=dueling)
    torch.manual_seed(3)
    trunk, value, advantage = hand_written(74, 5, [512, 512], dueling)
    observation = torch.randn(16, 74)
    if dueling:
        features = trunk(observation)
        a = advantage(features)
        expected = value(features) + a - a.mean(-1, keepdim=True)
    else:
        expected = trunk(observation)
    assert torch.equal(network(observation), expected)
    sizes = [p.shape for p in network.parameters()]
    if not dueling:
        assert sizes == [(512, 74), (512,), (512, 512), (512,), (5, 512), (5,)]
        assert list(network.state_dict()) == [
            "net.0.weight",
            "net.0.bias",
            "net.2.weight",
            "net.2.bias",
            "net.4.weight",
            "net.4.bias",
        ]
    else:
        assert sizes == [(512, 74), (512,), (512, 512), (512,), (1, 512), (1,), (5, 512), (5,)]
    assert sum(p.numel() for p in network.parameters()) == (74 * 512 + 512) + (512 * 512 + 512) + (
        (512 * 6 + 6) if dueling else (512 * 5 + 5)
    )


def test_dueling_values_are_the_state_value_plus_centred_advantages():
    torch.manual_seed(0)
    network = QNetwork(10, 4, (8,), dueling=True)
    observation = torch.randn(3, 10)
    q = network(observation)
    value = network.head.value(network.trunk(observation))
    assert torch.allclose(q.mean(-1, keepdim=True), value, atol=1e-6)
