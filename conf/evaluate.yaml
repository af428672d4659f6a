# failsafe_nav.evaluate: the training config groups, evaluated from a checkpoint.
#   python -m failsafe_nav.evaluate checkpoint=RUN_DIR_OR_FILE [localiser=particle_filter ...]
defaults:
  - config
  - _self_

checkpoint: ???

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/evaluate/${now:%Y-%m-%d}/${now:%H-%M-%S}
