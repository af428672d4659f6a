"""Configuration: schemas, validation and composition."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from failsafe_nav.config import schema  # noqa: F401  (registers the schemas)
from failsafe_nav.config.checks import ConfigError
from failsafe_nav.config.resolvers import register_resolvers
from failsafe_nav.config.validate import validate

register_resolvers()

CONFIG_DIR = Path(__file__).resolve().parents[2] / "conf"


def config_dir() -> str:
    if not (CONFIG_DIR / "config.yaml").is_file():
        raise FileNotFoundError(
            f"config directory {CONFIG_DIR} not found: install failsafe-nav from its repository "
            "checkout (pip install -e .) so conf/ sits beside the package"
        )
    return str(CONFIG_DIR)


def load_config(overrides: Sequence[str] = ()) -> DictConfig:
    """The composed and validated config for ``overrides`` (Hydra override syntax)."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    return validate(cfg)


__all__ = ["ConfigError", "CONFIG_DIR", "config_dir", "load_config", "validate"]
