"""Every stop rule from one rollout: the success-versus-false-goal trade-off of the arrival test.

Up to a stop rule's first firing the trajectory does not depend on the rule (the policy acts on
its observation, which holds no confidence), so one rollout with the robot never declaring scores
them all: a rule's episode ends at the first step where the reward's own
:class:`~failsafe_nav.transforms.stop_rule.StopRule` passes at the rule's confidence and no terminal
case that comes first in the reward's case order holds (:meth:`FailsafeReward.overrides_arrival`);
an episode where it never fires ends as the rollout did (collision, lost or timeout).
``tests/test_stop_rules.py`` checks the outcomes are those of real runs.

Reported per evaluation, per rule: its outcome rates; its **declarable** share, the episodes with a
step truly inside the radius at which the rule's test passes (and no terminal case overrides it),
which no rule at that confidence can beat; and the reliability diagram of its own declarations with
their expected calibration error. Then success at each false-goal budget (the confidence chosen on
validation episodes, a seed other than the held-out one). An episode an oracle planner found no
route for (``no_path``) is counted apart, never as a declaration.
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Sequence

import torch
from torchrl.envs import TransformedEnv

from failsafe_nav.evaluation.episodes import OUTCOMES, classify, episode_steps, reward_of, wilson_interval

PLAIN = "plain"  # the paper's rule: declare as soon as the believed distance is below goal_tolerance
RELIABILITY_BINS = 10


def rule_names(confidences: Sequence[float]) -> list[str]:
    """Column names of a scoring: ``plain`` then ``c=0.3`` ... (one per confidence)."""
    return [PLAIN, *(f"c={c:g}" for c in confidences)]


def check_confidences(confidences: Sequence[float], key: str = "eval.stop_confidences") -> list[float]:
    """The list as floats; ValueError in one line naming ``key`` where a value is outside [0, 1)."""
    values = [float(c) for c in confidences]
    bad = [c for c in values if not 0.0 <= c < 1.0]
    if bad:
        raise ValueError(f"{key}: every confidence must be in [0, 1), got {bad[0]:g}")
    return values


@contextlib.contextmanager
def never_declaring(env: TransformedEnv):
    """The env's reward with its arrival test off while inside: the robot never declares."""
    reward = reward_of(env)
    if reward is None:
        raise ValueError("scoring stop rules needs a FailsafeReward in the env chain")
    before = reward.declares_arrival
    reward.declares_arrival = False
    try:
        yield reward
    finally:
        reward.declares_arrival = before


@torch.no_grad()
def score_stop_rules(
    env: TransformedEnv, policy, seed: int, max_steps: int, confidences: Sequence[float]
) -> dict[str, torch.Tensor]:
    """One rollout from ``seed`` with the arrival test off, scored under the plain rule and the
    reward's own test at each of ``confidences``. Returns, on the CPU:

    - ``outcome`` (B, R) index into OUTCOMES, R = 1 + len(confidences) (:func:`rule_names` order);
    - ``declared_probability`` (B, R): the belief's arrival probability where the rule declared, else
      NaN (NaN in a ``no_path`` episode too: it is counted apart);
    - ``declared_step`` (B, R): the step it declared (1-based), 0 where it did not;
    - ``declarable`` (B, R) bool: some step was truly inside ``goal_tolerance`` with the rule's test
      passing there and no overriding terminal case: a rule that fired there would have succeeded;
    - ``closest_believed_approach_gap`` (B,) m: the true goal distance at the step the believed
      distance was smallest (a timing diagnostic, not a bound: it ignores whether any test passes);
    - ``non_psd_declarations`` (B,): steps inside the believed radius whose covariance was not
      positive semi-definite (no confidence accepts them; counted, never silently accepted);
    - ``confidences`` (R,), 0 for the plain rule.
    """
    thresholds = torch.tensor([0.0, *check_confidences(confidences)])
    with never_declaring(env) as reward:
        rule, tolerance = reward.stop_rule, reward.goal_tolerance
        steps = episode_steps(env, policy, seed, max_steps)
        td, _, _ = next(steps)
        b, device, rules = env.batch_size[0], td.device, len(thresholds)
        decided = torch.zeros(b, rules, dtype=torch.bool, device=device)
        declarable = torch.zeros_like(decided)
        outcome = torch.zeros(b, rules, dtype=torch.long, device=device)
        probability_at = torch.full((b, rules), torch.nan, device=device)
        step_at = torch.zeros(b, rules, dtype=torch.long, device=device)
        rollout_outcome = torch.zeros(b, dtype=torch.long, device=device)
        no_path = torch.zeros(b, dtype=torch.bool, device=device)
        closest = torch.full((b,), torch.inf, device=device)
        gap_at_closest = torch.full((b,), torch.nan, device=device)
        non_psd = torch.zeros(b, dtype=torch.long, device=device)
        for step, (td, now, running) in enumerate(steps, start=1):
            if "no_path" in td.keys():
                no_path |= td["no_path"].squeeze(-1) & running
            believed = now["goal_distance"].squeeze(-1)
            gap = torch.linalg.vector_norm(now["goal"] - now["pose"][:, :2], dim=-1)
            nearer = running & (believed < closest)
            closest = torch.where(nearer, believed, closest)
            gap_at_closest = torch.where(nearer, gap, gap_at_closest)
            passes, probability = rule.passes_at(now, thresholds)
            non_psd += (running & (believed < tolerance) & torch.isnan(probability)).long()
            can_fire = passes & (running & ~reward.overrides_arrival(now))[:, None]
            declarable |= can_fire & (gap < tolerance)[:, None]
            fires = can_fire & ~decided
            reached = torch.where(gap < tolerance, OUTCOMES.index("success"), OUTCOMES.index("false_goal"))
            outcome = torch.where(fires, reached[:, None], outcome)
            probability_at = torch.where(fires, probability[:, None], probability_at)
            step_at = torch.where(fires, step, step_at)
            decided |= fires
            ended = now["done"].squeeze(-1) & running
            rollout_outcome = torch.where(ended, classify(now), rollout_outcome)
    outcome = torch.where(decided, outcome, rollout_outcome[:, None])
    outcome = torch.where(no_path[:, None], OUTCOMES.index("no_path"), outcome)
    return {
        key: value.cpu()
        for key, value in {
            "outcome": outcome,
            "declared_probability": torch.where(no_path[:, None], torch.nan, probability_at),
            "declared_step": step_at,
            "declarable": declarable & ~no_path[:, None],
            "closest_believed_approach_gap": gap_at_closest,
            "non_psd_declarations": non_psd,
            "confidences": thresholds,
        }.items()
    }


def rule_rates(outcome: torch.Tensor) -> dict[str, float]:
    """Outcome rates of one rule's episodes (B,) with the Wilson interval of success and false goals."""
    n = len(outcome)
    rates = {f"{name}_rate": float((outcome == i).double().mean()) for i, name in enumerate(OUTCOMES)}
    for name in ("success", "false_goal"):
        rates[f"{name}_rate_ci95"] = list(wilson_interval(rates[f"{name}_rate"], n))
    return rates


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


def budget_label(budget: float) -> str:
    """The column suffix of a false-goal budget: ``5pct`` for 0.05, ``2.5pct`` for 0.025."""
    return f"{100 * budget:g}pct"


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
            **rule_rates(scored["outcome"][:, i]),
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


def rechosen_operating_points(
    section: dict, confidences: Sequence[float] | None = None, budgets: Sequence[float] | None = None
) -> list[dict]:
    """The operating points of a stored stop-rule section (``metrics.json``'s ``stop_rules``) chosen
    again, with no new rollout: on the plain rule and the rules of ``confidences`` alone (None: every
    stored rule), at ``budgets`` (None: the section's own). The same episodes scored with only those
    confidences give the same points, since each rule is scored on its own; a section without
    ``validation_rules`` (written before they were kept) is chosen on its held-out rules and says so."""
    keep = None if confidences is None else set(rule_names(confidences))
    missing = keep - set(section["rules"]) if keep is not None else set()
    if missing:
        raise ValueError(f"the section holds no rule {sorted(missing)[0]} (it has {', '.join(section['rules'])})")
    if budgets is None:
        budgets = [point["false_goal_budget"] for point in section["operating_points"]]

    def subset(rules: dict | None) -> dict | None:
        return None if rules is None else {name: r for name, r in rules.items() if keep is None or name in keep}

    return [
        operating_point(subset(section["rules"]), subset(section.get("validation_rules")), budget) for budget in budgets
    ]


def pool_reliability(diagrams: list[dict]) -> dict:
    """Several reliability diagrams of the same rule (one per seed) as one: counts added, means
    weighted by count, the expected calibration error recomputed."""
    bins = len(diagrams[0]["count"])
    counts = [sum(d["count"][i] for d in diagrams) for i in range(bins)]

    def pooled(key: str, i: int) -> float | None:
        if not counts[i]:
            return None
        return sum((d[key][i] or 0.0) * d["count"][i] for d in diagrams) / counts[i]

    mean_p = [pooled("mean_probability", i) for i in range(bins)]
    rate = [pooled("success_rate", i) for i in range(bins)]
    total = sum(counts)
    ece = sum(c / total * abs(r - p) for c, r, p in zip(counts, rate, mean_p) if c) if total else None
    return {
        "declarations": total,
        "count": counts,
        "mean_probability": mean_p,
        "success_rate": rate,
        "expected_calibration_error": ece,
    }


def pool_stop_rules(sections: list[dict]) -> dict:
    """Several seeds' stop-rule sections as one (the rules common to all): each rule's rates
    averaged over the seeds and its own reliability diagrams pooled (:func:`pool_reliability`; the
    same rule's declarations, never several rules'), and ``shown_rule``: the rule the seeds chose
    most often at the largest false-goal budget (the one whose diagram a plot shows)."""
    names = [name for name in sections[0]["rules"] if all(name in s["rules"] for s in sections)]
    rules = {}
    for name in names:
        rows = [s["rules"][name] for s in sections]
        rules[name] = {
            key: sum(r[key] for r in rows) / len(rows)
            for key in rows[0]
            if isinstance(rows[0][key], float | int) and all(isinstance(r.get(key), float | int) for r in rows)
        }
        if all("reliability" in r for r in rows):
            rules[name]["reliability"] = pool_reliability([r["reliability"] for r in rows])
    chosen = Counter(s["operating_points"][-1]["rule"] for s in sections if s["operating_points"][-1]["rule"])
    shown = next((name for name, _ in chosen.most_common() if name in rules), None)
    budgets = [point["false_goal_budget"] for point in sections[0]["operating_points"]]
    return {"rules": rules, "shown_rule": shown, "false_goal_budgets": budgets}


def format_stop_rules(summary: dict) -> str:
    """Two lines in words: each budget's operating point with the declarable share that bounds it,
    and each chosen rule's calibration."""
    points, calibration = [], []
    for point in summary["operating_points"]:
        budget = f"<= {point['false_goal_budget']:.0%} false goals"
        if point["rule"] is None:
            points.append(f"{budget}: no rule meets it")
            continue
        bound = f", declarable {point['declarable_rate']:.1%}" if "declarable_rate" in point else ""
        points.append(
            f"{budget}: success {point['success_rate']:.1%} at {point['rule']} "
            f"(false goals {point['false_goal_rate']:.1%}{bound}; chosen on {point['chosen_on']} episodes)"
        )
        rule = summary["rules"][point["rule"]]
        if "reliability" in rule:
            ece = rule["calibration_error"]
            calibration.append(
                f"{point['rule']} ECE {'n/a' if ece is None else f'{ece:.3f}'} over "
                f"{rule['reliability']['declarations']} declarations"
            )
    lines = "stop rules: " + "; ".join(points)
    if calibration:
        lines += "\ndeclared probability (per rule): " + "; ".join(dict.fromkeys(calibration))
    return lines


def evaluate_stop_rules(cfg, policy, env: TransformedEnv, make_validation_env) -> dict:
    """The stop-rule section of an evaluation (:func:`summarise_stop_rules`): ``env`` rolled out from
    ``cfg.eval.seed`` and the env ``make_validation_env()`` from ``cfg.eval.stop_validation_seed``
    (both never declaring), with the stop the policy was trained with recorded beside it."""
    confidences = check_confidences(cfg.eval.stop_confidences)
    held_out = score_stop_rules(env, policy, cfg.eval.seed, cfg.env.max_steps, confidences)
    validation_env = make_validation_env()
    try:
        validation = score_stop_rules(
            validation_env, policy, cfg.eval.stop_validation_seed, cfg.env.max_steps, confidences
        )
    finally:
        validation_env.close()
    reward = reward_of(env)
    summary = summarise_stop_rules(held_out, reward.goal_tolerance, validation, list(cfg.eval.false_goal_budgets))
    summary["trained_with"] = {"goal_confidence": reward.goal_confidence, "arrival_test": reward.arrival_test}
    return summary


def shown_rule(summary: dict) -> str | None:
    """The rule whose reliability diagram a plot shows: a pooled section's ``shown_rule``, else the
    rule chosen at the largest false-goal budget."""
    if "shown_rule" in summary:
        return summary["shown_rule"]
    return summary["operating_points"][-1]["rule"] if summary["operating_points"] else None


def plot_stop_rules(summaries: dict[str, dict], path) -> None:
    """One figure: success against false goals per arm (a curve over the confidences, the plain rule
    marked, each rule's declarable share as a hollow marker above it), and the reliability diagram
    of the declarations of one rule per arm (:func:`shown_rule`). ``summaries``: arm label ->
    :func:`summarise_stop_rules` or :func:`pool_stop_rules` output."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (trade, calibration) = plt.subplots(1, 2, figsize=(11, 4.6))
    budgets = set()
    for index, (label, summary) in enumerate(summaries.items()):
        colour = f"C{index % 10}"
        rules = summary["rules"]
        budgets.update(
            summary.get("false_goal_budgets", [p["false_goal_budget"] for p in summary.get("operating_points", [])])
        )
        names = [name for name in rules if name != PLAIN]
        false_goals = [100 * rules[n]["false_goal_rate"] for n in names]
        trade.plot(
            false_goals,
            [100 * rules[n]["success_rate"] for n in names],
            "o-",
            color=colour,
            label=textwrap.shorten(label, 60),
        )
        if all("declarable_rate" in rules[n] for n in names):
            trade.plot(
                false_goals, [100 * rules[n]["declarable_rate"] for n in names], "o:", color=colour, mfc="none", lw=0.8
            )
        for name in names:
            trade.annotate(
                f"{rules[name]['confidence']:g}",
                (100 * rules[name]["false_goal_rate"], 100 * rules[name]["success_rate"]),
                fontsize=7,
                xytext=(3, 3),
                textcoords="offset points",
            )
        if PLAIN in rules:
            trade.plot(100 * rules[PLAIN]["false_goal_rate"], 100 * rules[PLAIN]["success_rate"], "s", color=colour)
        name = shown_rule(summary)
        bins = rules.get(name, {}).get("reliability") if name else None
        if bins is None:
            continue
        kept = [i for i, c in enumerate(bins["count"]) if c]
        ece = bins["expected_calibration_error"]
        calibration.plot(
            [bins["mean_probability"][i] for i in kept],
            [bins["success_rate"][i] for i in kept],
            "o-",
            color=colour,
            label=f"{name}: ECE {ece:.3f}" if ece is not None else f"{name}: no declarations",
        )
    for budget in sorted(budgets):
        trade.axvline(100 * budget, color="0.6", lw=0.8, ls="--")
    trade.set_xlabel("false goals (% of episodes)")
    trade.set_ylabel("declared success (% of episodes)")
    trade.set_title("Stop rules per confidence (square: plain rule; hollow: declarable, the bound)", fontsize=9)
    trade.legend(fontsize=7, loc="lower right")
    calibration.plot([0, 1], [0, 1], color="0.6", lw=0.8)
    calibration.set_xlim(0, 1)
    calibration.set_ylim(0, 1.02)
    calibration.set_xlabel("declared arrival probability")
    calibration.set_ylabel("realised success of the declarations")
    calibration.set_title("Reliability of one rule's declarations (the loosest budget's rule)", fontsize=9)
    if calibration.get_legend_handles_labels()[0]:  # no arm may have declared at all
        calibration.legend(fontsize=7, loc="upper left")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
