"""Configuration: the root sections' schemas and their registration (``schema``; a
component's schema comes from its class, ``failsafe_nav.arguments``), validation (``validate``),
composition (``load_config``), Hydra's override parser (``overrides``), and the Hydra app (``cli``: the
entry-point decorator, its one-line errors, the callbacks, the resolvers and ``--help``).

The configs ship inside the package (``failsafe_nav/conf``), so a wheel install has them; a user's
own config dirs join Hydra's search path (``hydra.searchpath=[file://DIR]`` on the command line,
``load_config(..., config_dirs=[DIR])`` from Python).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from failsafe_nav.arguments import ConfigError
from failsafe_nav.config.cli import register_resolvers
from failsafe_nav.config.compose import CONFIG_DIR, config_dir
from failsafe_nav.config.overrides import check_command_overrides
from failsafe_nav.config.schema import register_all, register_schema
from failsafe_nav.config.validate import validate

register_resolvers()


def search_path_override(config_dirs: Sequence[str | Path]) -> list[str]:
    """``hydra.searchpath=[...]`` for extra config dirs (paths, ``file://`` or ``pkg://`` URLs)."""
    if not config_dirs:
        return []
    urls = []
    for entry in config_dirs:
        entry = str(entry)
        if "://" not in entry:
            folder = Path(entry).expanduser().resolve()
            if not folder.is_dir():
                raise ConfigError(f"config dir {entry} does not exist")
            entry = f"file://{folder}"
        urls.append(entry)
    return [f"hydra.searchpath=[{','.join(urls)}]"]


def load_config(
    overrides: Sequence[str] = (), config_dirs: Sequence[str | Path] = (), config_name: str = "config"
) -> DictConfig:
    """The composed and validated config for ``overrides`` (Hydra override syntax).

    ``config_dirs`` are searched after the shipped configs, so a user's own group options
    (``my_conf/localiser/mine.yaml``) can be selected by name (``localiser=mine``).
    """
    from hydra import compose, initialize_config_dir

    check_command_overrides(overrides)
    register_all()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(config_name=config_name, overrides=[*overrides, *search_path_override(config_dirs)])
    return validate(cfg)


__all__ = [
    "CONFIG_DIR",
    "ConfigError",
    "config_dir",
    "load_config",
    "register_schema",
    "search_path_override",
    "validate",
]
