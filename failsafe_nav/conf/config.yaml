# failsafe-nav: the composed config. Every group below is a folder beside this file.
defaults:
  - config_schema
  - env: default
  - map: mixed
  - localiser: ground_truth
  - reward: failsafe
  - train: default
  - agent: dqn      # after train: an agent option may set its own train defaults (agent=ppo)
  - teacher: none   # or a privileged planner that labels the student's states (DAgger): teacher=coastal_planner
  - logger: csv
  - eval: default
  - recorder: rerun
  - noise: default
  - world: default
  - optional arm: null
  - optional lever: null  # a safety lever of issue 40 (lever=clearance, collision_x3, one_step, single_dqn)
  - _self_

seed: 0
device: auto   # auto | cpu | cuda

hydra:
  help:
    app_name: failsafe-nav-train
    template: |-
      failsafe-nav-train (python -m failsafe_nav.train): train a navigator (agent=dqn, drqn or ppo)
      that acts on a localiser's pose, then evaluate it on held-out episodes. Outputs go to hydra.run.dir.

      Usage: failsafe-nav-train [group=option ...] [key=value ...]
             failsafe-nav-train -m key=a,b seed=0,1,2   (a sweep; hydra/launcher=joblib runs jobs in parallel)

      Config groups (group=option; the chain is simulator -> localiser -> binning -> reward):
      ${help_groups:}

      Main keys (key=value, current values shown):
        seed=${seed}  device=${device}
        train.total_frames=${train.total_frames}  train.frames_per_batch=${train.frames_per_batch}
        train.validation_every_frames=${train.validation_every_frames}  train.progress_bar=${train.progress_bar}
        env.num_envs=${env.num_envs}  env.max_steps=${env.max_steps}  env.sensor_range=${env.sensor_range} (m)
        env.observe_uncertainty=${env.observe_uncertainty}  env.observe_map=${env.observe_map}
        reward.goal_tolerance=${reward.goal_tolerance} (m)  reward.goal_confidence=${reward.goal_confidence}
        eval.episodes=${eval.episodes}  eval.seed=${eval.seed}  recorder.episodes=${recorder.episodes}
        resume=RUN_DIR          continue a run in place
        map=file map.path=PATH  a map file: a path, pkg://PACKAGE/PATH or an example name (bay, crossing, open_field)

      Your own options: hydra.searchpath=[file://DIR] adds DIR/<group>/<name>.yaml (docs/usage.md: extending).
      Show the composed config: --cfg job   Hydra's own options: --hydra-help
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # the job's overrides, e.g. localiser=particle_filter,reward=baseline,seed=1 (hashed when too long)
    subdir: ${sweep_subdir:${hydra.job.override_dirname}}
  callbacks:
    output_dir_check:
      _target_: failsafe_nav.config.cli.OutputDirCheck
    sweep_summary:
      _target_: failsafe_nav.config.cli.SweepSummary
  job:
    config:
      override_dirname:
        exclude_keys: [experiment]
