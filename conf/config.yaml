# failsafe-nav: the composed config. Every group below is a folder beside this file.
defaults:
  - config_schema
  - env: default
  - map: mixed
  - localiser: ground_truth
  - reward: failsafe
  - agent: dqn
  - train: default
  - logger: csv
  - _self_

seed: 0
device: auto   # auto | cpu | cuda

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [seed]
