# @package _global_
# A learner that takes the routes its localiser needs (issue 26): the route study's training and
# held-out episodes (route_mix, EKF-SLAM, 400k frames, arm=belief_route), with and without the
# coastal planner as a privileged teacher: RL only (teacher=none), DAgger + RL (teacher=coastal_planner),
# DAgger only (teacher=coastal_planner_dagger_only) and DAgger + RL weighted per state by ADVISOR
# (teacher=coastal_planner_advisor). PPO adds the asymmetric critic as an axis:
#   python -m failsafe_nav.train -m +experiment=teacher_study agent=dqn hydra.sweep.dir=multirun/teacher_study/dqn
#   python -m failsafe_nav.train -m +experiment=teacher_study agent=ppo agent.asymmetric_critic=false,true \
#     hydra.sweep.dir=multirun/teacher_study/ppo
#   python -m failsafe_nav.report multirun/teacher_study --out docs/teacher_study --reference teacher=none
# The oracle rows are the route study's planners on the same episodes (experiment/route_study.yaml).
defaults:
  - route_study
  - override /arm: belief_route  # the study's job as a single run too (the sweeper's arm is for its dir names)
  - _self_

hydra:
  sweeper:
    params:  # the route study's axes, narrowed to its main job, and the teacher's
      noise: default
      arm: belief_route
      teacher: none,coastal_planner,coastal_planner_dagger_only,coastal_planner_advisor
      seed: 0,1,2,3,4
