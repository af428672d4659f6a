# Held-out evaluation of the final policy (training's end and failsafe_nav.evaluate).
defaults:
  - /schema/eval/default@_here_
  - _self_

stop_validation_seed: ${train.validation_seed}  # the stop rules' validation episodes: another seed than eval.seed
