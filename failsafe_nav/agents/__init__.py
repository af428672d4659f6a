"""Agents: the Q-network and the DQN assembly."""

from failsafe_nav.agents.dqn import DQNAgent, make_actor, make_dqn
from failsafe_nav.agents.qnet import QNetwork

__all__ = ["DQNAgent", "make_actor", "make_dqn", "QNetwork"]
