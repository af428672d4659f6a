"""Agents: the seam the training loop uses (:class:`Agent`), DQN, PPO and the oracle planners."""

from failsafe_nav.agents.base import Agent, agent_class, learning_agent_class, make_agent
from failsafe_nav.agents.dqn import DQNAgent, make_actor
from failsafe_nav.agents.drqn import DRQNAgent
from failsafe_nav.agents.ppo import PPOAgent
from failsafe_nav.agents.qnet import QNetwork

__all__ = [
    "Agent",
    "DQNAgent",
    "DRQNAgent",
    "PPOAgent",
    "QNetwork",
    "agent_class",
    "learning_agent_class",
    "make_actor",
    "make_agent",
]
