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
  - eval: default
  - recorder: rerun
  - noise: default
  - optional arm: null
  - _self_

seed: 0
device: auto   # auto | cpu | cuda

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # the job's overrides, e.g. localiser=particle_filter,reward=baseline,seed=1 (hashed when too long)
    subdir: ${sweep_subdir:${hydra.job.override_dirname}}
  callbacks:
    output_dir_check:
      _target_: failsafe_nav.callbacks.OutputDirCheck
    sweep_summary:
      _target_: failsafe_nav.callbacks.SweepSummary
  job:
    config:
      override_dirname:
        exclude_keys: [experiment]
