defaults:
  - /schema/agent/dqn@_here_
  - _self_
