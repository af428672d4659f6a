"""Start-up checks: every field's range, plus the few rules that span fields."""

from __future__ import annotations

import dataclasses
import math

from omegaconf import DictConfig, ListConfig, OmegaConf

from failsafe_nav.config.checks import ConfigError


def _check_node(node: DictConfig, path: str) -> None:
    schema = OmegaConf.get_type(node)
    if dataclasses.is_dataclass(schema):
        for f in dataclasses.fields(schema):
            test = f.metadata.get("check")
            if test is None or f.name not in node:
                continue
            value = node[f.name]
            key = f"{path}.{f.name}" if path else f.name
            if isinstance(value, ListConfig):
                value = list(value)
            try:
                ok = test(value)
            except TypeError:
                ok = False
            if not ok:
                raise ConfigError(f"{key}={value!r} is not allowed: expected {f.metadata['allowed']}")
    for name in node:
        if isinstance(name, str) and name.startswith("min_"):
            other = "max_" + name[4:]
            if other in node and node[name] > node[other]:
                where = f"{path}." if path else ""
                raise ConfigError(
                    f"{where}{name}={node[name]!r} is greater than {where}{other}={node[other]!r}: expected min <= max"
                )
    for name, child in node.items_ex(resolve=False):
        key = f"{path}.{name}" if path else str(name)
        if isinstance(child, DictConfig):
            _check_node(child, key)
        elif isinstance(child, ListConfig):
            values = list(child)
            if any(isinstance(v, float) and not math.isfinite(v) for v in values):
                raise ConfigError(f"{key}={values!r} is not allowed: expected finite numbers")
        elif isinstance(child, float) and not math.isfinite(child):
            raise ConfigError(f"{key}={child!r} is not allowed: expected a finite number")


def validate(cfg: DictConfig) -> DictConfig:
    """Raise :class:`ConfigError` naming the first bad key; return ``cfg`` when all is well."""
    _check_node(cfg, "")
    if cfg.train.frames_per_batch % cfg.env.num_envs:
        raise ConfigError(
            f"train.frames_per_batch={cfg.train.frames_per_batch} is not a multiple of "
            f"env.num_envs={cfg.env.num_envs}: every batch must hold whole env steps"
        )
    if cfg.agent.eps_end > cfg.agent.eps_init:
        raise ConfigError(f"agent.eps_end={cfg.agent.eps_end} is greater than agent.eps_init={cfg.agent.eps_init}")
    if cfg.map.get("_target_", "").endswith("FileMap") and not cfg.map.path:
        raise ConfigError("map.path is empty: map=file needs map.path=/path/to/map.yaml")
    return cfg
