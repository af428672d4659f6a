"""The Hydra configs (a package so that Hydra finds them as ``pkg://failsafe_nav.conf``)."""
