"""Training: the one loop every learning agent runs through (``trainer``), its checkpoints and exact
resume (``checkpoint``, ``resume``), the start-up memory check (``memory``) and the run dir's one-writer
lock (``run_lock``)."""
