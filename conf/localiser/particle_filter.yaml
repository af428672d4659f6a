# FastSLAM 1.0: the paper's localiser (section 3.2).
defaults:
  - particle_filter_schema
  - _self_
