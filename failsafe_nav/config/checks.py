"""Range checks attached to config fields as dataclass metadata."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import field
from typing import Any


class ConfigError(ValueError):
    """A config value out of range; the message names the full key, the value and what is allowed."""


# old key -> new key: an old name on the command line fails with the new one named
RENAMED_KEYS = {
    "train.eval_every_frames": "train.validation_every_frames",
    "train.eval_episodes": "train.validation_episodes",
    "train.eval_seed": "train.validation_seed",
    # DQN's own keys moved to its schema when agents became selectable (agent=dqn,ppo)
    "train.init_random_frames": "agent.init_random_frames",
    "train.updates_per_batch": "agent.updates_per_batch",
    "train.checkpoint_replay_buffer": "agent.checkpoint_replay_buffer",
    "train.keep_replay_buffer": "agent.keep_replay_buffer",
}


def check_renamed_keys(overrides) -> None:
    """Raise :class:`ConfigError` naming the new key for an override that uses a renamed one."""
    from failsafe_nav.config.overrides import override_key

    for override in overrides:
        key = override_key(override)
        if key in RENAMED_KEYS:
            raise ConfigError(f"{key} was renamed {RENAMED_KEYS[key]}: use {RENAMED_KEYS[key]}=...")


def _check(test: Callable[[Any], bool], allowed: str) -> dict:
    return {"check": test, "allowed": allowed}


def positive() -> dict:
    return _check(lambda v: v > 0, "a number > 0")


def non_negative() -> dict:
    return _check(lambda v: v >= 0, "a number >= 0")


def at_least(low: int) -> dict:
    return _check(lambda v: v >= low, f"an integer >= {low}")


def probability() -> dict:
    return _check(lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")


def unit_interval_open() -> dict:
    return _check(lambda v: 0.0 <= v < 1.0, "a number in [0, 1)")


def each_in_unit_interval_open() -> dict:
    return _check(lambda v: all(0.0 <= float(c) < 1.0 for c in v), "a list of numbers in [0, 1)")


def each_probability_positive() -> dict:
    return _check(
        lambda v: len(v) > 0 and all(0.0 < float(c) <= 1.0 for c in v), "a non-empty list of numbers in (0, 1]"
    )


def non_empty() -> dict:
    return _check(lambda v: len(v) > 0, "a non-empty list")


def one_of(*options: str) -> dict:
    return _check(lambda v: v in options, "one of " + ", ".join(options))


def checked(default: Any, metadata: dict) -> Any:
    """A dataclass field with a default and a range check."""
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=metadata)
    return field(default=default, metadata=metadata)
