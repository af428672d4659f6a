# The paper's DQN (agents/dqn.py); its train defaults are train's own.
defaults:
  - /schema/agent/dqn@_here_
  - _self_

_target_: failsafe_nav.agents.DQNAgent
