# Equation (3) without r_lost: being lost is neither penalised nor terminal.
defaults:
  - failsafe
  - _self_

penalise_lost: false
terminate_on_lost: false
