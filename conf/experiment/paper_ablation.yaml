# @package _global_
# The paper's ablation: localiser {ground truth, particle filter} x reward {baseline, failsafe
# (r_lost)} x 3 seeds. Every job also evaluates its final policy under the particle filter
# (eval_under/particle_filter/), whatever it trained with.
#   python -m failsafe_nav.train -m +experiment=paper_ablation [hydra/launcher=joblib]
defaults:
  - /localiser@eval.under.particle_filter: particle_filter

hydra:
  sweeper:
    params:
      localiser: ground_truth,particle_filter
      reward: baseline,failsafe
      seed: 0,1,2
