# Held-out evaluation of the final policy (training's end and failsafe_nav.evaluate).
defaults:
  - /schema/eval/default@_here_
  - _self_
