# Held-out evaluation of the final policy (training's end and failsafe_nav.evaluate).
defaults:
  - default_schema
  - _self_
