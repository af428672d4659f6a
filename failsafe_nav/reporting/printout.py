"""What the commands print of an evaluation: one formatter per kind of line, every outcome share
written by :func:`format_rates`."""

from __future__ import annotations

from collections.abc import Sequence

from tqdm import tqdm

from failsafe_nav.evaluation.outcomes import OUTCOMES


def format_rates(summary: dict, outcomes: Sequence[str] = OUTCOMES, separator: str = "  ") -> str:
    """The share of each of ``outcomes`` in words: ``success 80.0%  collision 5.0%  ...``."""
    return separator.join(f"{outcome} {summary[f'{outcome}_rate']:.1%}" for outcome in outcomes)


def format_nees(summary: dict) -> str:
    """The summary's position error and NEES figures in words, or why there are none."""
    if summary.get("position_nees_mean") is None:
        if summary.get("position_error_rmse", 0.0) == 0.0:
            return "pose exact (the localiser is the ground truth)"
        return f"position RMSE {summary['position_error_rmse']:.3f} m, NEES n/a (the localiser reports no uncertainty)"
    return (
        f"position RMSE {summary['position_error_rmse']:.3f} m, "
        f"position NEES mean {summary['position_nees_mean']:.2f} median {summary['position_nees_median']:.2f}, "
        f"{summary['nees_within_95_fraction']:.1%} of steps <= 5.99 (honest: 95%)"
    )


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


class RolloutProgress:
    """A progress bar of the episodes a rollout has ended (an observer of
    :func:`~failsafe_nav.evaluation.rollout.rollout`), shown on a terminal only (tqdm's
    ``disable=None``: no carriage-return updates in a log file) and gone once all have ended."""

    def __init__(self, description: str, enabled: bool = True):
        self.description, self.enabled, self.bar = description, enabled, None

    def start(self, env, td) -> None:
        total = env.batch_size[0]
        self.bar = tqdm(
            total=total, desc=self.description, unit="episode", leave=False, disable=None if self.enabled else True
        )

    def step(self, now, active) -> None:
        self.bar.update(int((now["done"].squeeze(-1) & active).sum()))
        if self.bar.n >= self.bar.total:
            self.bar.close()
