"""References beside an evaluation, on its own held-out episodes: what the figure is to be read against.

- ``true_pose``: the same policy with the true pose (``localiser=ground_truth``), on by default
  (``eval.true_pose_reference``): how much of the figure the localisation costs. Not a bound (a
  policy trained on a belief may drive differently with the truth), but the usual reading of it.
- each planner of ``eval.references`` (``[coastal_planner, seen_map_planner]``): an oracle planner
  with the true map, and the seen-map planner with the robot's own information only.

Each is a full evaluation into ``<run dir>/references/<name>/`` (metrics.json, episodes.csv) on the
same episodes (the same ``eval.seed``: the scene draws do not depend on the localiser or the
policy, which :func:`paired_difference` checks episode by episode), and metrics.json's
``references`` holds its outcome rates, its operating points and the paired difference in
success from this evaluation's policy.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import torch
from omegaconf import DictConfig, open_dict

from failsafe_nav.arguments import build_from
from failsafe_nav.config.compose import compose_option
from failsafe_nav.evaluation.outcomes import OUTCOMES
from failsafe_nav.reporting.printout import format_rates
from failsafe_nav.reporting.run_folder import EPISODES, evaluate_to_dir, with_section, write_metrics

TRUE_POSE = "true_pose"
REFERENCES = "references"  # <run dir>/references/<name>/
GROUND_TRUTH_TARGET = "failsafe_nav.localisation.GroundTruthLocaliser"
Z95 = 1.959964


def reference_configs(cfg: DictConfig) -> dict[str, DictConfig]:
    """name -> the config of each reference evaluation of ``cfg`` (recordings, traces and
    references of their own off)."""
    quiet = cfg.copy()
    with open_dict(quiet):
        quiet.recorder.backend, quiet.eval.trace_episodes = "none", 0
        quiet.eval.references, quiet.eval.true_pose_reference = [], False
    configs = {}
    if cfg.eval.true_pose_reference and cfg.localiser.get("_target_") != GROUND_TRUTH_TARGET:
        true_pose = with_section(quiet, "localiser", compose_option("localiser", "ground_truth", "localiser"))
        with open_dict(true_pose):
            # a zero covariance passes the exact test at any confidence exactly when truly inside: every
            # stop rule is the plain one, with no false goal, so there is nothing to score
            true_pose.eval.stop_confidences = []
        configs[TRUE_POSE] = true_pose
    for name in cfg.eval.references:
        configs[name] = with_section(quiet, "agent", compose_option("agent", name, "eval.references"))
    return configs


def episode_column(path: Path, column: str) -> list[str]:
    """One column of an ``episodes.csv``, in episode order."""
    with path.open(newline="") as handle:
        return [row[column] for row in csv.DictReader(handle)]


def paired_difference(mine: Path, theirs: Path) -> dict:
    """Success of the policy of ``mine`` minus that of ``theirs`` (two ``episodes.csv``), per
    episode, in points: the mean and its 95% interval (normal approximation of the paired
    differences, each -1, 0 or +1). ValueError where the files do not hold the same episodes
    (straight start-goal distances differ)."""
    if episode_column(mine, "straight_distance") != episode_column(theirs, "straight_distance"):
        raise ValueError(f"{mine} and {theirs} do not hold the same episodes: no paired comparison")
    success = [torch.tensor([o == "success" for o in episode_column(p, "outcome")]).double() for p in (mine, theirs)]
    difference = success[0] - success[1]
    n = len(difference)
    mean = float(difference.mean())
    half = Z95 * float(difference.std()) / math.sqrt(n) if n > 1 else math.nan
    return {"episodes": n, "mean": 100 * mean, "ci95": [100 * (mean - half), 100 * (mean + half)]}


def reference_summary(summary: dict) -> dict:
    """What metrics.json's ``references`` keeps of a reference's evaluation."""
    kept = {f"{o}_rate": summary[f"{o}_rate"] for o in OUTCOMES}
    kept["success_rate_ci95"] = summary.get("success_rate_ci95")
    if "stop_rules" in summary:
        kept["operating_points"] = [
            {key: point.get(key) for key in ("false_goal_budget", "rule", "success_rate", "declarable_rate")}
            for point in summary["stop_rules"]["operating_points"]
        ]
    return kept


def evaluate_references(cfg: DictConfig, policy, output_dir: str | Path, device=None) -> dict[str, dict]:
    """Each reference of ``cfg`` evaluated into ``output_dir/references/<name>/`` (the true-pose one
    with ``policy`` itself, the planners built from their options), with the paired difference from
    ``output_dir/episodes.csv`` (this evaluation's, written first)."""
    results = {}
    for name, variant in reference_configs(cfg).items():
        folder = Path(output_dir) / REFERENCES / name
        reference = policy if name == TRUE_POSE else build_from(variant.agent)
        kept = reference_summary(evaluate_to_dir(variant, reference, folder, device))
        kept["paired_success_difference"] = paired_difference(Path(output_dir) / EPISODES, folder / EPISODES)
        results[name] = kept
    return results


def evaluate_with_references(
    cfg: DictConfig, policy, output_dir: str | Path, device=None, extra: dict | None = None, parts=None
) -> dict:
    """:func:`~failsafe_nav.reporting.run_folder.evaluate_to_dir` (with the caller's ``parts``),
    then its references on the same episodes, kept in the summary's ``references`` and in metrics.json."""
    summary = evaluate_to_dir(cfg, policy, output_dir, device, extra, parts)
    references = evaluate_references(cfg, policy, output_dir, device)
    if references:
        summary["references"] = references
        write_metrics(summary, cfg, Path(output_dir))
    return summary


def format_references(references: dict[str, dict]) -> str:
    """One line per reference: its success (and at the largest false-goal budget), and this
    policy's paired difference from it."""
    lines = []
    for name, ref in references.items():
        label = "same policy, true pose" if name == TRUE_POSE else name
        points = ref.get("operating_points") or []
        at_budget = ""
        if points and points[-1]["rule"] is not None:
            at_budget = f", {points[-1]['success_rate']:.1%} at <= {points[-1]['false_goal_budget']:.0%} false goals"
        paired = ref["paired_success_difference"]
        low, high = paired["ci95"]
        lines.append(
            f"reference {label}: success {ref['success_rate']:.1%}{at_budget} "
            f"({format_rates(ref, ('collision', 'timeout'), ', ')}); this policy {paired['mean']:+.1f} points "
            f"[{low:+.1f}, {high:+.1f}] paired over {paired['episodes']} episodes"
        )
    return "\n".join(lines)
