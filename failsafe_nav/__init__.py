"""failsafe-nav: localisation-aware mapless navigation with DQN, TorchRL and Hydra."""

from __future__ import annotations

from failsafe_nav.config import ConfigError, load_config

__all__ = ["ConfigError", "load_config", "make_env", "load_policy"]


def make_env(cfg, num_envs: int | None = None, seed: int | None = None, device=None):
    """The whole environment chain for ``cfg`` (see :func:`failsafe_nav.pipeline.make_env`)."""
    from failsafe_nav.pipeline import make_env as _make_env  # torch: not on `import failsafe_nav` (--help)

    return _make_env(cfg, num_envs=num_envs, seed=seed, device=device)


def load_policy(checkpoint_path, env=None, device="cpu"):
    """The greedy actor of a checkpoint file or a run dir (see :func:`failsafe_nav.training.checkpoint.load_policy`)."""
    from failsafe_nav.training.checkpoint import load_policy as _load_policy  # torch, as make_env

    return _load_policy(checkpoint_path, env=env, device=device)
