# failsafe_nav.evaluate: the training config groups, evaluated from a checkpoint.
#   python -m failsafe_nav.evaluate checkpoint=RUN_DIR_OR_FILE [localiser=particle_filter ...]
defaults:
  - config
  - _self_

checkpoint: null  # required, except for the oracle planners (agent=coastal_planner, shortest_planner)

hydra:
  help:
    app_name: failsafe-nav-evaluate
    template: |-
      failsafe-nav-evaluate (python -m failsafe_nav.evaluate): evaluate a trained policy on held-out
      episodes, under the localiser and map it trained with unless overridden.

      Usage: failsafe-nav-evaluate checkpoint=RUN_DIR_OR_FILE [group=option ...] [key=value ...]
        checkpoint=RUN_DIR loads RUN_DIR/checkpoints/best.pt (the selected weights), else latest.pt;
        a .pt file loads that file. The training run's overrides are inherited.
             failsafe-nav-evaluate agent=coastal_planner|shortest_planner|belief_planner [group=option ...]
        an ORACLE planner on the true map, followed from the believed pose: no checkpoint.

      Config groups (group=option):
      ${help_groups:}

      Main keys (current values shown):
        eval.episodes=${eval.episodes}  eval.seed=${eval.seed}  recorder.episodes=${recorder.episodes}
        device=${device}  localiser=...  map=...  (evaluate under another localiser or map)

      Show the composed config: --cfg job   Hydra's own options: --hydra-help
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/evaluate/${now:%Y-%m-%d}/${now:%H-%M-%S}
