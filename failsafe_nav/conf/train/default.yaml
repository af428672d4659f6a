# The train section as failsafe_nav/config/schema.py's TrainConfig declares it (typed by the root schema).
