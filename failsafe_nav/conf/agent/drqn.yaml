# @package _global_
# Recurrent DQN (agents/drqn.py) with the train settings its sequences need: each batch gives every
# env 32 steps, cut into two stored sequences of agent.sequence_length = 16 steps.
defaults:
  - /schema/agent/drqn@agent
  - _self_
env:
  num_envs: 32
train:
  frames_per_batch: 1024  # 32 envs x 32 steps
agent:
  _target_: failsafe_nav.agents.DRQNAgent
  updates_per_batch: 8  # of 32 sequences x 16 steps each
