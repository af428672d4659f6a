# @package _global_
# Clipped PPO with GAE (agents/ppo.py), with the train settings an on-policy agent needs: large
# batches from many envs, each learnt from for agent.epochs passes and dropped. The agent's own keys
# are under agent.*; command-line train.* and env.* overrides still win.
defaults:
  - /schema/agent/ppo@agent
  - _self_
agent:
  _target_: failsafe_nav.agents.PPOAgent
env:
  num_envs: 64
train:
  frames_per_batch: 4096  # 64 envs x 64 steps per batch
  total_frames: 1000000
