"""The validation episodes that choose ``best.pt``: the training map as a whole, or each family of
a mixed training map on its own (``train.select_by``).

A mix's validation success is dominated by its easy families: on ``map=route_mix`` a checkpoint
can gain on scatter and corridor while it loses on strait and inlet and still be chosen (issue 40).
With ``train.select_by=worst_family`` (or ``mean_family``) every component of the mix gets its own
``train.validation_episodes`` episodes, logged under ``eval/family/<name>/``, and the checkpoint
that maximises the worst (or the mean) family's success is kept.
"""

from __future__ import annotations

import dataclasses

import torch
from omegaconf import DictConfig

from failsafe_nav.arguments import ConfigError
from failsafe_nav.evaluation import evaluate_policy, summarise
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator
from failsafe_nav.sim.maps.mixed import MixedMap
from failsafe_nav.transforms.reward import reward_of

FAMILY_SCALARS = ("success_rate", "collision_rate", "timeout_rate", "false_goal_rate", "mean_return")


class OneFamily(MapGenerator):
    """One component of a :class:`MixedMap`, its maps padded to the mix's landmark slots (so that a
    chain sized for the mix runs it)."""

    def __init__(self, mix: MixedMap, name: str):
        self.component = mix.components[mix.names.index(name)]
        self.max_landmarks = mix.max_landmarks

    def generate(self, n: int, generator: torch.Generator, device) -> MapBatch:
        return self.component.generate(n, generator, device).pad_to(self.max_landmarks)


def families(cfg: DictConfig, generator: MapGenerator) -> list[str] | None:
    """The families ``train.select_by`` validates one by one (None: the training map as a whole);
    a family rule on a map that is not a mix is refused in one line."""
    rule = cfg.train.select_by  # one of mix, worst_family, mean_family (the schema checks it)
    if rule == "mix":
        return None
    if not isinstance(generator, MixedMap):
        raise ConfigError(
            f"train.select_by={rule} validates each family of a mixed training map, and "
            f"{type(generator).__name__} is one family: use train.select_by=mix (or a map with components)"
        )
    return list(generator.names)


def validation_env_count(cfg: DictConfig, generator: MapGenerator) -> int:
    """How many validation envs the run holds: ``train.validation_episodes`` per family."""
    names = families(cfg, generator)
    return cfg.train.validation_episodes * (len(names) if names else 1)


class Validation:
    """The run's validation envs (built once, seeded with ``train.validation_seed`` every time, so
    every validation plays the same episodes) and the score that ranks checkpoints."""

    def __init__(self, parts, cfg: DictConfig, device):
        self.rule = cfg.train.select_by
        self.seed, self.max_steps = cfg.train.validation_seed, cfg.env.max_steps
        episodes = cfg.train.validation_episodes
        names = families(cfg, parts.map_generator)
        if names is None:
            self.envs = {None: parts.env(num_envs=episodes, seed=self.seed, device=device)}
        else:
            self.envs = {
                name: dataclasses.replace(parts, map_generator=OneFamily(parts.map_generator, name)).env(
                    num_envs=episodes, seed=self.seed, device=device
                )
                for name in names
            }

    def run(self, actor) -> dict:
        """The greedy ``actor`` on the validation episodes: the summary over all of them, with, per
        family, ``families[name]`` (:data:`FAMILY_SCALARS`), and ``score`` (success, mean return) by
        the rule, which a later checkpoint must beat to be kept."""
        results = {name: evaluate_policy(env, actor, self.seed, self.max_steps) for name, env in self.envs.items()}
        if None in results:
            summary = results[None][0]
            return {**summary, "score": (summary["success_rate"], summary["mean_return"])}
        tolerance = reward_of(next(iter(self.envs.values()))).goal_tolerance
        pooled = {key: pool([records[key] for _, records in results.values()]) for key in common_keys(results)}
        per_family = {name: {key: summary[key] for key in FAMILY_SCALARS} for name, (summary, _) in results.items()}
        success = [family["success_rate"] for family in per_family.values()]
        returns = [family["mean_return"] for family in per_family.values()]
        chosen = min(success) if self.rule == "worst_family" else sum(success) / len(success)
        return {**summarise(pooled, tolerance), "families": per_family, "score": (chosen, sum(returns) / len(returns))}


def common_keys(results: dict) -> list[str]:
    """The per-episode records every family has (a localiser's map records are on all or none)."""
    keys = [set(records) for _, records in results.values()]
    return sorted(set.intersection(*keys))


def pool(records: list[torch.Tensor]) -> torch.Tensor:
    """Per-episode records of several rollouts as one batch; per-step ones (B, T) padded with NaN
    (an ended episode's value) to the longest rollout."""
    if records[0].dim() == 1:
        return torch.cat(records)
    steps = max(r.shape[1] for r in records)
    return torch.cat([torch.nn.functional.pad(r, (0, steps - r.shape[1]), value=float("nan")) for r in records])
