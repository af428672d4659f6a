"""Every stop rule from one rollout: the success-versus-false-goal trade-off of the arrival test.

Up to a rule's first firing the trajectory does not depend on the rule (the policy's observation
holds no confidence), so one rollout that never declares scores them all: a rule's episode ends
where the reward's own :class:`~failsafe_nav.transforms.stop_rule.StopRule` first passes at its
confidence and no earlier case of the reward's order holds (:meth:`FailsafeReward.overrides_arrival`),
else as the rollout did (``tests/test_stop_rules.py`` checks these are the outcomes of real runs).
Per rule: outcome rates, the **declarable** share (a step truly inside the radius where the test
passes: no rule at that confidence can beat it) and the reliability of its own declarations; then
success at each false-goal budget, the rule chosen on validation episodes. ``no_path`` episodes (an
oracle planner found no route) are counted apart, never as declarations.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

from failsafe_nav.evaluation.outcomes import OUTCOMES, ended_outcome, goal_gap, no_path_episodes, outcome_rates
from failsafe_nav.evaluation.rollout import rollout
from failsafe_nav.transforms.reward import FailsafeReward, reward_of
from failsafe_nav.transforms.stop_rule import check_confidences

PLAIN = "plain"  # the paper's rule: declare as soon as the believed distance is below goal_tolerance
RELIABILITY_BINS = 10


def rule_names(confidences: Sequence[float]) -> list[str]:
    """Column names of a scoring: ``plain`` then ``c=0.3`` ... (one per confidence)."""
    return [PLAIN, *(f"c={c:g}" for c in confidences)]


@torch.no_grad()
def score_stop_rules(
    env: TransformedEnv, policy, seed: int, max_steps: int, confidences: Sequence[float], observers=()
) -> dict[str, torch.Tensor]:
    """One rollout from ``seed`` with the arrival test off, scored under the plain rule and the
    reward's own test at each of ``confidences`` (:func:`score_rollout`)."""
    thresholds = torch.tensor([0.0, *check_confidences(confidences)])
    reward = reward_of(env)
    if reward is None:
        raise ValueError("scoring stop rules needs a FailsafeReward in the env chain")
    with reward.never_declaring():
        episodes = rollout(env, policy, seed, max_steps, observers)
    return score_rollout(episodes, reward, thresholds)


def score_rollout(episodes: TensorDictBase, reward: FailsafeReward, thresholds: torch.Tensor) -> dict:
    """A never-declaring rollout (:func:`~failsafe_nav.evaluation.rollout.rollout`) scored under
    the reward's stop rule at each confidence of ``thresholds`` (R,; 0 is the plain rule). On the CPU:
    ``outcome`` (B, R) index into OUTCOMES (:func:`rule_names` order): where the rule first fires,
    success or false goal by the true distance, else as the rollout ended; ``declared_probability``
    (B, R), the belief's arrival probability where the rule declared, else NaN (and in a ``no_path``
    episode, counted apart); ``declared_step`` (B, R), 1-based, 0 where it did not; ``declarable``
    (B, R) bool, some step truly inside ``goal_tolerance`` with the rule's test passing and no
    overriding terminal case (a rule firing there would have succeeded); ``closest_believed_approach_gap``
    (B,) m, the true goal distance at the first step of smallest believed distance (a timing
    diagnostic, not a bound); ``non_psd_declarations`` (B,), steps inside the believed radius whose
    covariance was not positive semi-definite (no confidence accepts them: counted, never accepted
    silently); ``confidences`` (R,), 0 for the plain rule."""
    steps = episodes["steps"]
    active, rows = steps["active"], steps.reshape(-1)
    shape, tolerance = active.shape, reward.goal_tolerance
    passes, probability = reward.stop_rule.passes_at(rows, thresholds)
    passes, probability = passes.reshape(*shape, -1), probability.reshape(shape)
    can_fire = passes & (active & ~reward.overrides_arrival(rows).reshape(shape))[..., None]  # (B, T, R)
    gap = goal_gap(steps)
    inside = gap < tolerance
    decided, first = can_fire.any(1), can_fire.long().argmax(1)  # (B, R): fires, and at which step
    reached = torch.where(inside, OUTCOMES.index("success"), OUTCOMES.index("false_goal"))
    outcome = torch.where(decided, reached.gather(1, first), ended_outcome(steps)[:, None])
    no_path = no_path_episodes(steps)
    believed = steps["goal_distance"].squeeze(-1)
    running_believed = torch.where(active, believed, torch.inf)
    closest = running_believed.argmin(1, keepdim=True)  # the first step of the smallest believed distance
    gap_at_closest = torch.where(running_believed.gather(1, closest) < torch.inf, gap.gather(1, closest), torch.nan)
    declared_probability = torch.where(decided & ~no_path[:, None], probability.gather(1, first), torch.nan)
    scored = {
        "outcome": torch.where(no_path[:, None], OUTCOMES.index("no_path"), outcome),
        "declared_probability": declared_probability,
        "declared_step": torch.where(decided, first + 1, 0),
        "declarable": (can_fire & inside[..., None]).any(1) & ~no_path[:, None],
        "closest_believed_approach_gap": gap_at_closest[:, 0],
        "non_psd_declarations": (active & (believed < tolerance) & torch.isnan(probability)).sum(1),
        "confidences": thresholds,
    }
    return {key: value.cpu() for key, value in scored.items()}


def reliability(probability: torch.Tensor, success: torch.Tensor, bins: int = RELIABILITY_BINS) -> dict:
    """Reliability diagram of declared probabilities against realised success (both (N,), pooled
    declarations): per equal-width bin on [0, 1] the count, mean declared probability and success
    rate, and the expected calibration error sum_b n_b / N |success_b - probability_b|."""
    keep = ~torch.isnan(probability)
    probability, success = probability[keep].double(), success[keep].double()
    n = len(probability)
    index = (probability * bins).long().clamp(0, bins - 1)
    counts = torch.bincount(index, minlength=bins)
    mean_p = torch.bincount(index, probability, minlength=bins) / counts.clamp_min(1)
    rate = torch.bincount(index, success, minlength=bins) / counts.clamp_min(1)
    ece = float((counts / max(n, 1) * (rate - mean_p).abs()).sum()) if n else None
    return {
        "declarations": n,
        "bin_edges": [i / bins for i in range(bins + 1)],
        "count": counts.tolist(),
        "mean_probability": [float(v) if c else None for v, c in zip(mean_p, counts)],
        "success_rate": [float(v) if c else None for v, c in zip(rate, counts)],
        "expected_calibration_error": ece,
    }


def operating_point(held_out: dict, validation: dict | None, budget: float) -> dict:
    """Success at <= ``budget`` false goals: the rule with the highest success among those whose
    false-goal rate is within the budget on the ``validation`` rules (the held-out ones themselves
    where there are none, flagged), reported on the held-out rules with its declarable share and
    calibration error. None where no rule meets it."""
    chooser = validation if validation is not None else held_out
    eligible = [r for r in chooser if chooser[r]["false_goal_rate"] <= budget + 1e-12]
    point = {"false_goal_budget": budget, "chosen_on": "validation" if validation is not None else "held_out"}
    if not eligible:
        return {**point, "rule": None, "success_rate": None, "false_goal_rate": None}
    # most success; among ties the fewer false goals, then the higher confidence
    best = max(
        eligible,
        key=lambda r: (chooser[r]["success_rate"], -chooser[r]["false_goal_rate"], chooser[r]["confidence"]),
    )
    chosen = held_out[best]
    return {
        **point,
        "rule": best,
        "confidence": chosen["confidence"],
        "success_rate": chosen["success_rate"],
        "false_goal_rate": chosen["false_goal_rate"],
        "success_rate_ci95": chosen["success_rate_ci95"],
        "validation_success_rate": chooser[best]["success_rate"],
        "validation_false_goal_rate": chooser[best]["false_goal_rate"],
        # absent from sections written before they were kept
        **{key: chosen[key] for key in ("declarable_rate", "calibration_error") if key in chosen},
    }


def rules_of(scored: dict[str, torch.Tensor]) -> dict[str, dict]:
    """Each rule of a scoring (:func:`score_stop_rules`): name -> its confidence, outcome rates,
    declarable share and the reliability diagram of its own declarations."""
    names = rule_names(scored["confidences"][1:].tolist())
    success = scored["outcome"] == OUTCOMES.index("success")
    rules = {}
    for i, name in enumerate(names):
        diagram = reliability(scored["declared_probability"][:, i], success[:, i])
        rules[name] = {
            "confidence": float(scored["confidences"][i]),
            **outcome_rates(scored["outcome"][:, i], ("success", "false_goal")),
            "declarable_rate": float(scored["declarable"][:, i].double().mean()),
            "calibration_error": diagram["expected_calibration_error"],
            "reliability": diagram,
        }
    return rules


def summarise_stop_rules(
    scored: dict[str, torch.Tensor],
    tolerance: float,
    validation: dict[str, torch.Tensor] | None,
    budgets: Sequence[float],
) -> dict:
    """The stop-rule section of an evaluation's metrics: ``rules`` (name -> :func:`rules_of`),
    ``validation_rules`` (the same on the validation episodes, what the operating points were chosen
    on, kept so that :func:`rechosen_operating_points` can choose them again on another grid or
    budget), ``operating_points`` (one per false-goal budget), ``closest_believed_approach_inside``
    (share of episodes whose closest believed approach was truly inside the radius: a timing
    diagnostic that ignores the belief's test, so no bound) and ``non_psd_declarations`` (steps)."""
    rules = rules_of(scored)
    chooser = rules_of(validation) if validation is not None else None
    closest_gap = scored["closest_believed_approach_gap"]
    return {
        "episodes": int(scored["outcome"].shape[0]),
        "rules": rules,
        **({"validation_rules": chooser} if chooser is not None else {}),
        "operating_points": [operating_point(rules, chooser, budget) for budget in budgets],
        "closest_believed_approach_inside": float((closest_gap < tolerance).double().mean()),
        "non_psd_declarations": int(scored["non_psd_declarations"].sum()),
    }
