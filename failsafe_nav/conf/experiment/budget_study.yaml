# @package _global_
# What frames buy (issue 40): the main job (the README's first command: EKF-SLAM, map=route_mix,
# arm=belief_route) trained to 4M frames per seed, with the held-out evaluation a run stopped at
# 400k and at 1.6M frames would write (train.evaluate_at_frames: budgets/<frames>/ of each run dir,
# the same weights, episodes and figures as that shorter run; the 4M figures are the run dir's own).
# Validation every 100k frames, as the route study, so every budget is chosen the same way; the held-out
# episodes are the route study's (its maps: the default mix, strait, inlet, islands held out, crossing,
# bay, and the true pose), so its planner rows are this study's references:
#   python -m failsafe_nav.train -m +experiment=budget_study hydra/launcher=joblib hydra.sweep.dir=multirun/budget_study
#   python -m failsafe_nav.evaluate -m +experiment=route_study agent=coastal_planner,seen_map_planner \
#     arm=belief_route noise=default seed=0 hydra.sweep.dir=multirun/route_study_planners
# Behind the safety mask, as the README's main job trains (docs/learnable_gap.md: 3 seeds to 4M):
#   ... +experiment=budget_study agent.action_mask=true hydra.sweep.dir=multirun/budget_study_mask
# Checkpoint selection per family is an axis of its own: add train.select_by=mix,worst_family.
# Rerunning with the same hydra.sweep.dir continues it: finished jobs keep their metrics.json and are
# neither trained nor evaluated again, interrupted ones resume exactly from their last checkpoint. A
# run of 4M frames with its three evaluations took about an hour as one of two one-thread joblib jobs
# on 2 cores (2026-12-24).
defaults:
  - route_study
  - override /arm: belief_route  # the study's job as a single run too (the sweeper's arm is for its dir names)
  - _self_

train:
  total_frames: 4000000
  evaluate_at_frames: [400000, 1600000]
  checkpoint_every_frames: 400000  # each holds the replay buffer (about 0.4 GB once it is full)

hydra:
  sweeper:
    params:  # the route study's main job, at every budget of one run
      noise: default
      arm: belief_route
      seed: 0,1,2,3,4
