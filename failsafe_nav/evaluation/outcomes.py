"""How each episode ended and what it drove: the outcome records of a rollout and their rates."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from failsafe_nav.evaluation.rollout import at_end, step_sum
from failsafe_nav.transforms.reward import TERMINATION_CAUSES, FailsafeReward

# no_path: an oracle planner found no free route from start to goal (the episode still runs, as the
# planner drives on, but is counted apart)
OUTCOMES = ("success", "collision", "lost", "false_goal", "timeout", "no_path")
OUTCOME_RATES = tuple(f"{outcome}_rate" for outcome in OUTCOMES)  # the summary keys of their shares

# the outcome of an episode that did not truly reach the goal, by its termination cause (running and
# truncated: timeout); and as an OUTCOMES index per TERMINATION_CAUSES index, built once
OUTCOME_OF_CAUSE = {"goal_believed": "false_goal", "collision": "collision", "lost": "lost"}
OUTCOME_INDEX_OF_CAUSE = torch.tensor([OUTCOMES.index(OUTCOME_OF_CAUSE.get(c, "timeout")) for c in TERMINATION_CAUSES])


def outcome_names(outcomes) -> list[str]:
    """The OUTCOMES name of each index in ``outcomes`` (an episode record's ``outcome``)."""
    return [OUTCOMES[int(i)] for i in outcomes]


def outcome_of(success: torch.Tensor, termination: torch.Tensor) -> torch.Tensor:
    """Outcome index into :data:`OUTCOMES` (same shape) of episodes that ended truly at the goal
    (``success``, bool) or else for the reason ``termination`` (index into TERMINATION_CAUSES)."""
    table = OUTCOME_INDEX_OF_CAUSE.to(termination.device)
    return torch.where(success, OUTCOMES.index("success"), table[termination])


def classify(final: TensorDictBase) -> torch.Tensor:
    """Outcome index into :data:`OUTCOMES` of each step of ``final`` (any batch shape, from its
    ``success`` and the reward's ``termination`` cause).

    success: declared arrival and was truly within the goal tolerance (the reward's ``success``).
    collision: hit a landmark or left the bounds. lost: ended by the reward's lost case.
    false_goal: declared arrival, truly was not there. timeout: ran out of steps without declaring
    (inside the radius or not: ``inside_at_timeout_rate`` counts the former).
    """
    return outcome_of(final["success"].squeeze(-1), final["termination"].squeeze(-1))


def ended_outcome(steps: TensorDictBase) -> torch.Tensor:
    """(B,) the OUTCOMES index of each row's episode at the step it ended (as the rollout ran)."""
    return at_end(classify(steps), steps["done"].squeeze(-1) & steps["active"], 0)


def no_path_episodes(steps: TensorDictBase) -> torch.Tensor:
    """(B,) bool: a planning policy found no route in the episode (its ``no_path``, while running)."""
    return (steps.get("no_path", torch.zeros_like(steps["active"])) & steps["active"]).any(1)


def outcome_records(rollout: TensorDictBase, env: TransformedEnv, reward: FailsafeReward) -> dict:
    """Per episode (B,): outcome (index into OUTCOMES), return, length (steps), path_length (m,
    true), straight_distance (m, start to goal), final_goal_distance (m, true, when it ended),
    lost_steps, blind_length (m driven with fewer than the reward's ``min_landmarks`` real landmarks
    within sensor range of the true pose; a step is blind where it starts blind, as the planner
    charges a cell's cost to the moves out of it) and declared_probability (the belief's
    P(true distance < goal_tolerance) at the step it declared arrival; NaN where it did not)."""
    steps, start = rollout["steps"], rollout["reset"]
    live = steps["active"].float()
    ended = steps["done"].squeeze(-1) & steps["active"]
    before = torch.cat([start["pose"][:, None, :2], steps["pose"][:, :-1, :2]], 1)
    step_length = torch.linalg.vector_norm(steps["pose"][..., :2] - before, dim=-1)
    blind = (env.base_env.landmarks_in_range(before) < reward.min_landmarks).float()
    outcome = torch.where(no_path_episodes(steps), OUTCOMES.index("no_path"), ended_outcome(steps))
    declared = ended & (steps["termination"].squeeze(-1) == TERMINATION_CAUSES.index("goal_believed"))
    # computed for every step: no host read to find the declaring ones
    probability = reward.stop_rule.arrival_probability(steps.reshape(-1)).reshape(live.shape)
    return {
        "outcome": outcome,
        "return": at_end(steps["episode_reward"].squeeze(-1), ended, 0.0),
        "length": step_sum(live),
        "path_length": step_sum(live * step_length),
        "straight_distance": torch.linalg.vector_norm(start["goal"] - start["pose"][:, :2], dim=-1),
        "final_goal_distance": at_end(goal_gap(steps), ended, 0.0),
        "lost_steps": step_sum(live * steps["lost"].squeeze(-1).float()),
        "blind_length": step_sum(live * step_length * blind),
        "declared_probability": at_end(probability, declared, torch.nan),
    }


def goal_gap(steps: TensorDictBase) -> torch.Tensor:
    """(B, T) m: the true distance to the goal after each step."""
    return torch.linalg.vector_norm(steps["goal"] - steps["pose"][..., :2], dim=-1)


def wilson_interval(rate: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial rate from ``n`` trials."""
    if n == 0:
        return (0.0, 1.0)
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def outcome_rates(outcome: torch.Tensor, with_interval: Sequence[str] = OUTCOMES) -> dict:
    """The share of each outcome among episodes ``outcome`` (B,), and the 95% Wilson interval of
    those named in ``with_interval``."""
    # a count over B: no float32 noise in metrics.json
    rates = {f"{name}_rate": float((outcome == i).double().mean()) for i, name in enumerate(OUTCOMES)}
    for name in with_interval:
        rates[f"{name}_rate_ci95"] = list(wilson_interval(rates[f"{name}_rate"], len(outcome)))
    return rates


def summarise_outcomes(records: dict[str, torch.Tensor], tolerance: float) -> dict:
    """Rates of each outcome (with a 95% Wilson interval), return, length, path, SPL and the
    timeouts truly inside ``tolerance`` (m). SPL uses the straight start-goal distance as the
    shortest path (a lower bound where obstacles are in the way, so an upper bound on the true SPL)."""
    outcome = records["outcome"]
    success = (outcome == OUTCOMES.index("success")).float()
    shortest = records["straight_distance"]
    spl = success * shortest / torch.maximum(records["path_length"], shortest).clamp_min(1e-6)
    false_goal = outcome == OUTCOMES.index("false_goal")
    timed_out_inside = (outcome == OUTCOMES.index("timeout")) & (records["final_goal_distance"] < tolerance)
    declared = records["declared_probability"]
    return {
        "episodes": len(outcome),
        **outcome_rates(outcome),
        "mean_return": float(records["return"].mean()),
        "mean_length": float(records["length"].mean()),
        "path_length": float(records["path_length"].mean()),
        "spl": float(spl.mean()),
        "lost_step_fraction": float(records["lost_steps"].sum() / records["length"].sum().clamp_min(1)),
        # timeouts that ended truly inside the goal radius: arrivals the robot never declared
        "inside_at_timeout_rate": float(timed_out_inside.double().mean()),
        # metres driven blind (fewer than min_landmarks landmarks in sensor range of the true pose)
        "blind_length_mean": float(records["blind_length"].mean()),
        # the belief's own arrival probability where it declared (mean over declarations)
        "declared_probability_mean": None
        if bool(torch.isnan(declared).all())
        else float(declared[~torch.isnan(declared)].double().mean()),
        # how far from the goal the robot truly was when it believed it had arrived (m)
        "false_goal_distance_mean": float(records["final_goal_distance"][false_goal].mean())
        if false_goal.any()
        else 0.0,
    }
