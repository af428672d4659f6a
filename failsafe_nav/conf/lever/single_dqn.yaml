# @package _global_
# A safety lever (issue 40): plain DQN targets (the target network picks and scores the next action)
# instead of double DQN's (the online network picks, the target network scores), whose smaller
# overestimation might value a risky shortcut differently.
agent:
  double_dqn: false
