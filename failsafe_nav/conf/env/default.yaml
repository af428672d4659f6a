# The env section as failsafe_nav/config/schema.py's EnvConfig declares it (typed by the root schema).
