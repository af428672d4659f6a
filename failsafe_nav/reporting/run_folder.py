"""A held-out evaluation written to a folder: metrics.json, episodes.csv, trajectories.npz,
recordings/ and stop_rules.png; and the extra evaluations of ``eval.under`` and ``eval.maps``."""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf, open_dict
from torchrl.envs import TransformedEnv

from failsafe_nav.evaluation.episodes import evaluate_policy
from failsafe_nav.evaluation.outcomes import OUTCOMES, outcome_names
from failsafe_nav.evaluation.stop_rules import score_stop_rules, summarise_stop_rules
from failsafe_nav.pipeline import RunParts, run_parts
from failsafe_nav.recording import RerunRecorder
from failsafe_nav.recording.trace import EpisodeTrace
from failsafe_nav.reporting.printout import RolloutProgress, format_nees, format_rates
from failsafe_nav.reporting.stop_rule_figure import plot_stop_rules
from failsafe_nav.transforms.reward import reward_of
from failsafe_nav.transforms.stop_rule import check_confidences

log = logging.getLogger(__name__)

METRICS = "metrics.json"
EPISODES = "episodes.csv"
TRAJECTORIES = "trajectories.npz"
RECORDINGS = "recordings"
STOP_RULES_PLOT = "stop_rules.png"  # success against false goals per confidence, and the reliability diagram
UNDER = (
    "eval_under"  # run_dir/eval_under/<name>/ holds the extra evaluations (other localisers, map_<name>: other maps)
)
BUDGETS = "budgets"  # train.evaluate_at_frames: budgets/<frames>/ of a run dir, each laid out as a run dir
MAP_PREFIX = "map_"


def make_recorder(cfg: DictConfig):
    if cfg.recorder.backend == "none" or cfg.recorder.episodes == 0:
        return None

    r = cfg.recorder
    return RerunRecorder(r.episodes, particles=r.particles, rays=r.rays, landmark_radius=cfg.env.landmark_radius)


def with_localiser(cfg: DictConfig, localiser: DictConfig) -> DictConfig:
    """``cfg`` with its localiser replaced (interpolations such as ``${env.dt}`` resolve in it)."""
    return with_section(cfg, "localiser", localiser)


def with_section(cfg: DictConfig, section: str, value: DictConfig) -> DictConfig:
    """``cfg`` with its ``section`` (``localiser``, ``map``) replaced."""
    out = cfg.copy()
    with open_dict(out):
        out[section] = value
    return out


def write_episodes_csv(records: dict[str, torch.Tensor], path: Path) -> None:
    """One row per episode: its outcome and every per-episode record (per-step ones are left out)."""
    columns = [key for key in records if key != "outcome" and records[key].dim() == 1]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["episode", "outcome", *columns])
        for i in range(len(records["outcome"])):
            writer.writerow(
                [i, OUTCOMES[int(records["outcome"][i])], *(f"{float(records[c][i]):.6g}" for c in columns)]
            )


def write_metrics(summary: dict, cfg: DictConfig, output_dir: Path) -> None:
    """``output_dir/metrics.json``: the summary and the resolved config."""
    config = OmegaConf.to_container(cfg, resolve=True)
    (output_dir / METRICS).write_text(json.dumps({**summary, "config": config}, indent=2))


def evaluate_to_dir(
    cfg: DictConfig,
    policy,
    output_dir: str | Path,
    device=None,
    extra: dict | None = None,
    parts: RunParts | None = None,
) -> dict:
    """``cfg.eval.episodes`` seeded greedy episodes (``cfg.eval.seed``) of ``policy`` in the chain of
    ``cfg``; writes the summary (plus ``extra`` and the config) to ``metrics.json``, one row per
    episode to ``episodes.csv``, the first ``eval.trace_episodes`` step by step to
    ``trajectories.npz`` and the first ``recorder.episodes`` to ``recordings/episode_<i>.rrd``.
    With ``eval.stop_confidences`` the summary's ``stop_rules`` holds every stop rule scored on the
    same episodes (and on ``eval.stop_validation_seed``'s, which choose the confidence of each
    false-goal budget), drawn in ``stop_rules.png``. ``parts``: the caller's
    :class:`~failsafe_nav.pipeline.RunParts` of ``cfg`` (the trainer's, the evaluate command's), so
    that the chain is built from the classes resolved once; without, they are resolved here."""
    parts = parts if parts is not None and parts.cfg is cfg else run_parts(cfg)
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    recorder = make_recorder(cfg)
    traced = max(cfg.eval.trace_episodes, recorder.episodes if recorder is not None else 0)
    env = parts.env(num_envs=cfg.eval.episodes, seed=cfg.eval.seed, device=device)
    trace = EpisodeTrace(traced) if traced else None
    bar = cfg.train.progress_bar
    summary, records = evaluate_policy(
        env, policy, cfg.eval.seed, cfg.env.max_steps, trace, [RolloutProgress("held-out episodes", bar)]
    )
    if cfg.eval.stop_confidences:
        summary["stop_rules"] = evaluate_stop_rules(
            cfg,
            policy,
            env,
            lambda: parts.env(num_envs=cfg.eval.episodes, seed=cfg.eval.stop_validation_seed, device=device),
        )
        plot_stop_rules({"this policy": summary["stop_rules"]}, output_dir / STOP_RULES_PLOT)
    summary.update(extra or {})
    write_metrics(summary, cfg, output_dir)
    write_episodes_csv(records, output_dir / EPISODES)
    if trace is not None:
        trace.save(output_dir / TRAJECTORIES)
        if recorder is not None:
            recorder.write(trace, outcome_names(records["outcome"]), output_dir / RECORDINGS)
    env.close()
    return summary


def evaluate_under(cfg: DictConfig, policy, run_dir: str | Path, device=None) -> dict[str, dict]:
    """The same evaluation under each localiser of ``cfg.eval.under``, into ``run_dir/eval_under/<name>/``,
    and on each map of ``cfg.eval.maps`` (with the run's own localiser), into ``eval_under/map_<name>/``;
    none with ``eval.extra_evaluations=false``."""
    if not cfg.eval.get("extra_evaluations", True):
        return {}
    variants = [(name, with_localiser(cfg, localiser)) for name, localiser in cfg.eval.under.items()]
    variants += [
        (MAP_PREFIX + name, with_section(cfg, "map", map_cfg)) for name, map_cfg in cfg.eval.get("maps", {}).items()
    ]
    results = {}
    for name, variant in variants:
        results[name] = evaluate_to_dir(variant, policy, Path(run_dir) / UNDER / name, device)
        log.info("under %s: %s, %s", name, format_rates(results[name]), format_nees(results[name]))
    return results


def evaluate_stop_rules(cfg: DictConfig, policy, env: TransformedEnv, make_validation_env) -> dict:
    """The stop-rule section of an evaluation
    (:func:`~failsafe_nav.evaluation.stop_rules.summarise_stop_rules`): ``env`` rolled out from
    ``cfg.eval.seed`` and the env ``make_validation_env()`` from ``cfg.eval.stop_validation_seed``
    (both never declaring), with the stop the policy was trained with recorded beside it."""
    confidences = check_confidences(cfg.eval.stop_confidences)
    bar = cfg.train.progress_bar
    held_out = score_stop_rules(
        env, policy, cfg.eval.seed, cfg.env.max_steps, confidences, [RolloutProgress("stop rules, held-out", bar)]
    )
    validation_env = make_validation_env()
    try:
        progress = [RolloutProgress("stop rules, validation", bar)]
        validation = score_stop_rules(
            validation_env, policy, cfg.eval.stop_validation_seed, cfg.env.max_steps, confidences, progress
        )
    finally:
        validation_env.close()
    reward = reward_of(env)
    summary = summarise_stop_rules(held_out, reward.goal_tolerance, validation, list(cfg.eval.false_goal_budgets))
    summary["trained_with"] = {"goal_confidence": reward.goal_confidence, "arrival_test": reward.arrival_test}
    return summary
