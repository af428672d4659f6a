"""The stop-rule figure of one or several evaluations, and the pooling of several seeds' stop-rule
sections into one (each rule's own declarations pooled, never several rules')."""

from __future__ import annotations

from collections import Counter

from failsafe_nav.evaluation.stop_rules import PLAIN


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
