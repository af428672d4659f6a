"""Training: the DQN loop, its logging and its checkpoints."""
