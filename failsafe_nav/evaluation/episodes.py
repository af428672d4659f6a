"""Seeded evaluation episodes: one rollout, every per-episode record, and their summary."""

from __future__ import annotations

import torch
from torchrl.envs import TransformedEnv

from failsafe_nav.evaluation.localisation import localisation_records, map_records, summarise_localisation
from failsafe_nav.evaluation.outcomes import outcome_records, summarise_outcomes
from failsafe_nav.evaluation.rollout import FinalMap, rollout
from failsafe_nav.localisation.base import localiser_of
from failsafe_nav.transforms.reward import reward_of

PLANNED = ("planned_blind_length", "planned_spread")  # what a planning policy planned, where it plans


@torch.no_grad()
def run_episodes(env: TransformedEnv, policy, seed: int, max_steps: int, trace=None, observers=()) -> dict:
    """One episode per env row from seed ``seed``: the per-episode records (B,) on the CPU of
    :func:`~failsafe_nav.evaluation.outcomes.outcome_records` and
    :func:`~failsafe_nav.evaluation.localisation.localisation_records`, the localiser's map quality
    where it keeps a map (:func:`~failsafe_nav.evaluation.localisation.map_records`), and
    planned_blind_length (m, an oracle planner's planned route) and planned_spread (m, the
    belief-space planner's predicted largest std at the goal) where the policy plans. ``trace`` (an
    :class:`~failsafe_nav.recording.trace.EpisodeTrace`) records the first rows step by step; further
    ``observers`` watch the rollout (:func:`~failsafe_nav.evaluation.rollout.rollout`: a progress bar)."""
    localiser, reward = localiser_of(env), reward_of(env)
    if reward is None:
        raise ValueError("an evaluation needs a FailsafeReward in the env chain: it decides how episodes end")
    final_map = FinalMap(localiser) if localiser is not None else None
    observers = [o for o in (final_map, trace, *observers) if o is not None]
    episodes = rollout(env, policy, seed, max_steps, observers)
    records = {**outcome_records(episodes, env, reward), **localisation_records(episodes, reward.goal_tolerance)}
    records.update({name: getattr(policy, name).clone() for name in PLANNED if getattr(policy, name, None) is not None})
    if final_map is not None and final_map.means is not None:
        records.update(map_records(episodes, env, final_map))
    return {key: value.cpu() for key, value in records.items()}


def summarise(records: dict[str, torch.Tensor], tolerance: float = 0.5) -> dict:
    """The evaluation's summary: :func:`~failsafe_nav.evaluation.outcomes.summarise_outcomes` and
    :func:`~failsafe_nav.evaluation.localisation.summarise_localisation`, and what a planning policy
    planned against what it realised; ``tolerance`` (m) is the reward's goal tolerance."""
    summary = {**summarise_outcomes(records, tolerance), **summarise_localisation(records)}
    if "planned_blind_length" in records:
        summary["planned_blind_length_mean"] = float(records["planned_blind_length"].mean())
    if "planned_spread" in records:  # predicted (belief-space planner) against realised spread, over declarations
        declared = ~torch.isnan(records["declared_probability"]) & ~torch.isnan(records["planned_spread"])
        for name, key in (("planned_spread_median", "planned_spread"), ("declared_spread_median", "final_spread")):
            summary[name] = float(records[key][declared].median()) if declared.any() else None
    return summary


def evaluate_policy(
    env: TransformedEnv, policy, seed: int, max_steps: int, trace=None, observers=()
) -> tuple[dict, dict[str, torch.Tensor]]:
    """Summary and per-episode records of one seeded batch of episodes."""
    records = run_episodes(env, policy, seed, max_steps, trace, observers)
    return summarise(records, reward_of(env).goal_tolerance), records
