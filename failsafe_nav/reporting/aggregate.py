"""Finding the runs of a sweep, grouping them by arm and aggregating their metrics over seeds."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from failsafe_nav.config.overrides import override_key, override_value, without_keys
from failsafe_nav.evaluation.outcomes import OUTCOME_RATES
from failsafe_nav.evaluation.stop_rules import operating_point, rule_names
from failsafe_nav.reporting.run_folder import BUDGETS, METRICS, UNDER

AS_TRAINED = "as trained"
# reported per arm: mean and standard deviation over seeds
REPORTED = (
    *OUTCOME_RATES,
    "lost_step_fraction",
    "position_error_rmse",
    "position_error_max",
    "path_length",
    "spl",
    "mean_return",
    "heading_error_rmse",
    "position_nees_mean",
    "position_nees_median",
    "nees_within_95_fraction",
    "inside_at_timeout_rate",
    "spread_at_goal_median",
)
# the localiser's own map when the episodes ended (n/a where it keeps none), after the stop rules' columns
MAP_REPORTED = ("landmarks_mapped_mean", "duplicate_fraction", "landmark_error_mean")
# per false-goal budget of eval.false_goal_budgets, from metrics.json's stop_rules (n/a in older runs):
# success at the operating point, the declarable share of its rule (the bound it cannot beat) and the
# expected calibration error of that rule's own declarations
STOP_RULE_FIGURES = ("success", "declarable", "calibration_error")


def stop_rule_key(figure: str, budget: float) -> str:
    """``success_at_5pct_false_goals`` (``declarable_at_...``, ``calibration_error_at_...``)."""
    return f"{figure}_at_{100 * budget:g}pct_false_goals"  # 5pct for 0.05, 2.5pct for 0.025


def budgets_of(runs: list[Run]) -> list[float]:
    """Every false-goal budget an evaluation of ``runs`` reports an operating point at, ascending."""
    found = {
        point["false_goal_budget"]
        for run in runs
        for metrics in run.evaluations.values()
        for point in (metrics.get("stop_rules") or {}).get("operating_points", [])
    }
    return sorted(found)


def reported_keys(budgets: list[float]) -> list[str]:
    """The metrics a report aggregates, with the stop rules' columns of ``budgets``."""
    per_budget = [stop_rule_key(figure, budget) for budget in budgets for figure in STOP_RULE_FIGURES]
    return [*REPORTED, *per_budget, *MAP_REPORTED]


# what does not make an arm: the seed, and settings that change what a run shows, not what it learns
IGNORED_OVERRIDES = ("seed", "experiment", "train.progress_bar", "recorder", "recorder.episodes", "logger")


@dataclass
class Run:
    """One training job: its dir, its overrides and its evaluations (name -> metrics)."""

    path: Path
    overrides: list[str]
    evaluations: dict[str, dict] = field(default_factory=dict)

    @property
    def seed(self) -> str:
        return next((override_value(o) for o in self.overrides if override_key(o) == "seed"), "0")

    @property
    def arm_overrides(self) -> tuple[str, ...]:
        return tuple(sorted(without_keys(self.overrides, IGNORED_OVERRIDES)))


@dataclass
class SweepRuns:
    complete: list[Run]
    incomplete: dict[Path, str]  # run dir -> why


def find_runs(sweep_dir: str | Path, stop_confidences: list[float] | None = None) -> SweepRuns:
    """Every training run below ``sweep_dir`` (a Hydra job dir, or a dir with ``config.yaml`` and
    ``checkpoints/``); complete ones have a ``metrics.json`` and no ``error.txt``. With
    ``stop_confidences`` the operating points are chosen again on those confidences alone (see
    :func:`with_stop_rule_metrics`); a run that cannot be is left out with the reason.

    A run with ``budgets/<frames>/`` (``train.evaluate_at_frames``) counts as a run per budget, each
    with ``train.total_frames=<frames>`` among its overrides (the run itself with its own total), so
    the budgets are the report's arms and their seeds are paired."""
    sweep_dir = Path(sweep_dir)
    candidates = {p.parent.parent for p in sweep_dir.rglob(".hydra/overrides.yaml")}
    candidates |= {p.parent for p in sweep_dir.rglob("config.yaml") if (p.parent / "checkpoints").is_dir()}
    complete, incomplete = [], {}
    for path in sorted(candidates):
        if (path / "error.txt").is_file():
            incomplete[path] = (path / "error.txt").read_text().strip()
            continue
        overrides_file = path / ".hydra" / "overrides.yaml"
        overrides = (yaml.safe_load(overrides_file.read_text()) or []) if overrides_file.is_file() else [path.name]
        runs = [(path, list(overrides))]
        budgets = sorted((path / BUDGETS).glob(f"*/{METRICS}"), key=lambda m: int(m.parent.name))
        if budgets:  # a budget is complete once its folder is, also while the run goes on
            others = [o for o in overrides if not o.startswith("train.total_frames=")]
            total = yaml.safe_load((path / "config.yaml").read_text())["train"]["total_frames"]
            runs = [(path, [*others, f"train.total_frames={total}"])]
            runs += [(m.parent, [*others, f"train.total_frames={m.parent.name}"]) for m in budgets]
        for run_path, run_overrides in runs:
            if not (run_path / METRICS).is_file():
                incomplete[run_path] = f"no {METRICS} (still running, or stopped before its final evaluation)"
                continue
            try:
                complete.append(Run(run_path, run_overrides, evaluations_of(run_path, stop_confidences)))
            except json.JSONDecodeError as err:
                incomplete[run_path] = f"unreadable metrics ({err})"
            except ValueError as err:  # operating points that cannot be chosen again (with_stop_rule_metrics)
                incomplete[run_path] = str(err)
    return SweepRuns(complete, incomplete)


def evaluations_of(path: Path, stop_confidences: list[float] | None = None) -> dict[str, dict]:
    """A run dir's evaluations: its own (:data:`AS_TRAINED`) and each of ``eval_under/``."""
    evaluations = {AS_TRAINED: with_stop_rule_metrics(json.loads((path / METRICS).read_text()), stop_confidences)}
    for metrics in sorted((path / UNDER).glob(f"*/{METRICS}")):
        evaluations[metrics.parent.name] = with_stop_rule_metrics(json.loads(metrics.read_text()), stop_confidences)
    return evaluations


def with_stop_rule_metrics(metrics: dict, stop_confidences: list[float] | None = None) -> dict:
    """``metrics`` with the headline figures of its ``stop_rules`` section as flat keys
    (:func:`stop_rule_key`), per false-goal budget: success at the operating point (None where no
    rule meets the budget), its rule's declarable share and calibration error (None in sections
    written before they were kept); untouched where there is no section. With ``stop_confidences``
    the points are chosen again on the plain rule and those confidences alone, from the stored
    validation rules (ValueError naming what is missing)."""
    rules = metrics.get("stop_rules")
    if not rules:
        return metrics
    points = rules["operating_points"]
    if stop_confidences is not None:
        if "validation_rules" not in rules:
            raise ValueError(
                "its stop rules keep no validation rates (evaluated before they were kept): the points "
                "cannot be chosen again without choosing on the held-out episodes"
            )
        points = rechosen_operating_points(rules, stop_confidences)
    flat = {}
    for point in points:
        budget = point["false_goal_budget"]
        flat[stop_rule_key("success", budget)] = point["success_rate"]
        flat[stop_rule_key("declarable", budget)] = point.get("declarable_rate")
        flat[stop_rule_key("calibration_error", budget)] = point.get("calibration_error")
    return {**metrics, **flat}


def arm_labels(runs: list[Run]) -> dict[tuple[str, ...], str]:
    """A short label per arm: the overrides that differ between arms (all of them if one arm)."""
    arms = sorted({run.arm_overrides for run in runs})
    common = set.intersection(*(set(arm) for arm in arms)) if len(arms) > 1 else set()
    return {arm: ",".join(o for o in arm if o not in common) or "default" for arm in arms}


def mean_std(values: list[float | None]) -> tuple[float | None, float | None]:
    """Mean and sample standard deviation (0 for one value) of the defined values; None, None
    when none is (NEES under ground truth, or metrics written before a metric existed)."""
    values = [v for v in values if v is not None]
    if not values:
        return None, None
    n = len(values)
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return mean, std


def aggregate(runs: list[Run]) -> list[dict]:
    """One row per (arm, evaluation): seeds, and mean/std over seeds of every reported metric
    (:func:`reported_keys` of the runs' false-goal budgets)."""
    labels = arm_labels(runs)
    keys = reported_keys(budgets_of(runs))
    groups: dict[tuple[tuple[str, ...], str], list[Run]] = defaultdict(list)
    for run in runs:
        for evaluation in run.evaluations:
            groups[(run.arm_overrides, evaluation)].append(run)
    rows = []
    for (arm, evaluation), members in sorted(groups.items(), key=lambda item: (item[0][1] != AS_TRAINED, item[0])):
        row = {
            "arm": labels[arm],
            "evaluation": evaluation,
            "seeds": len(members),
            "seed_list": " ".join(sorted(run.seed for run in members)),
            "episodes": sum(run.evaluations[evaluation]["episodes"] for run in members),
        }
        for key in keys:
            row[f"{key}_mean"], row[f"{key}_std"] = mean_std([run.evaluations[evaluation].get(key) for run in members])
        rows.append(row)
    return rows


def per_run(runs: list[Run]) -> list[dict]:
    """One row per (run, evaluation): its arm, seed and dir name, and each reported metric as the run
    measured it (the values :func:`aggregate` averages), so a later rerun can be checked seed by seed."""
    labels = arm_labels(runs)
    keys = reported_keys(budgets_of(runs))
    rows = []
    for run in sorted(runs, key=lambda r: (labels[r.arm_overrides], r.seed, r.path.name)):
        for evaluation, metrics in sorted(run.evaluations.items(), key=lambda item: (item[0] != AS_TRAINED, item[0])):
            row = {"arm": labels[run.arm_overrides], "evaluation": evaluation, "seed": run.seed, "run": run.path.name}
            rows.append({**row, "episodes": metrics["episodes"], **{key: metrics.get(key) for key in keys}})
    return rows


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
