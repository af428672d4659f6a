# @package _global_
# paper_ablation sized for a 2-core laptop CPU (about 40 min with hydra/launcher=joblib):
#   python -m failsafe_nav.train -m +experiment=paper_ablation_cpu hydra/launcher=joblib
defaults:
  - paper_ablation

train:
  total_frames: 400000
  validation_every_frames: 100000
  checkpoint_every_frames: 100000
  progress_bar: false
