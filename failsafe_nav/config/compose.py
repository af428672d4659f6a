"""One group option composed on its own (``agent=coastal_planner``), inside or outside a Hydra app."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import HydraException
from omegaconf import DictConfig

from failsafe_nav.arguments import ConfigError
from failsafe_nav.config.schema import register_all

CONFIG_DIR = Path(__file__).resolve().parents[1] / "conf"


def config_dir() -> str:
    """The shipped config dir (``failsafe_nav/conf``)."""
    if not (CONFIG_DIR / "config.yaml").is_file():
        raise FileNotFoundError(f"config directory {CONFIG_DIR} not found: the failsafe-nav install is incomplete")
    return str(CONFIG_DIR)


def group_options(group: str) -> list[str]:
    """The shipped options of ``group`` (``conf/<group>/*.yaml``), sorted; [] where it is no group."""
    return sorted(path.stem for path in (CONFIG_DIR / group).glob("*.yaml"))


def compose_option(group: str, name: str, key: str) -> DictConfig:
    """The ``group`` section of the root config composed with ``group=name``, its interpolations
    (``${env.dt}``) unresolved, so that it resolves in whichever config it is placed. Inside a Hydra
    app the app's search path finds a user's own options too. ConfigError naming ``key`` for an
    option that does not exist."""
    register_all()
    overrides = [f"{group}={name}"]
    try:
        if GlobalHydra.instance().is_initialized():
            root = compose(config_name="config", overrides=overrides)
        else:
            with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
                root = compose(config_name="config", overrides=overrides)
    except HydraException:
        raise ConfigError(
            f"{key}: no {group} option {name!r} (the shipped ones: {', '.join(group_options(group))})"
        ) from None
    return root[group]
