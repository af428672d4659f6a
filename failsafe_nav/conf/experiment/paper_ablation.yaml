# @package _global_
# The paper's ablation: localiser {ground truth, the paper's particle filter (FastSLAM 1.0)} x
# reward {baseline, failsafe (r_lost)} x 3 seeds. Every job also evaluates its final policy under
# that filter (eval_under/particle_filter/), whatever it trained with.
#   python -m failsafe_nav.train -m +experiment=paper_ablation [hydra/launcher=joblib]
defaults:
  - /localiser@eval.under.particle_filter: particle_filter_paper

hydra:
  sweeper:
    params:
      localiser: ground_truth,particle_filter_paper
      reward: baseline,failsafe
      seed: 0,1,2
