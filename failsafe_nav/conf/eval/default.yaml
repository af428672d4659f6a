# Held-out evaluation of the final policy (training's end and failsafe_nav.evaluate).
stop_validation_seed: ${train.validation_seed}  # the stop rules' validation episodes: another seed than eval.seed
