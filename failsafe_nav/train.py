"""``python -m failsafe_nav.train [overrides]``: train a DQN navigator (Hydra entry point).

``resume=RUN_DIR`` continues a run in place; a run whose output dir already holds its own
checkpoint (a requeued cluster job, the same sweep started again) continues from it
(``train.auto_resume``).
"""

from __future__ import annotations

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from failsafe_nav.cli import check_writable, hydra_task
from failsafe_nav.evaluation import format_nees


def format_summary(summary: dict, output_dir: str) -> str:
    rates = "  ".join(f"{k.removesuffix('_rate')} {summary[k]:.1%}" for k in ("success_rate", "collision_rate", "lost_rate", "false_goal_rate", "timeout_rate"))
    lines = [
        f"evaluation over {summary['episodes']} held-out seeded episodes (weights of frame "
        f"{summary['selected_frames']}, validation success {summary['validation_success_rate']:.1%}): {rates}",
        f"mean return {summary['mean_return']:.1f}, mean length {summary['mean_length']:.1f} steps, "
        f"SPL {summary['spl']:.3f}, position RMSE {summary['position_error_rmse']:.3f} m, {format_nees(summary)}",
    ]
    for name, under in summary.get("under", {}).items():
        lines.append(f"under {name}: success {under['success_rate']:.1%}, collision {under['collision_rate']:.1%}, "
                     f"lost {under['lost_rate']:.1%}, position RMSE {under['position_error_rmse']:.3f} m, {format_nees(under)}")
    lines += [
        f"trained {summary['train_frames']} frames in {summary['train_seconds']:.0f} s "
        f"({summary['train_frames_per_s']:.0f} frames/s)",
        f"outputs: {output_dir} (metrics.json, episodes.csv, recordings/, checkpoints/, logs/)",
    ]
    return "\n".join(lines)


@hydra_task
def train(cfg: DictConfig, output_dir: str) -> dict:
    from failsafe_nav.training.resume import existing_run, resume_config
    from failsafe_nav.training.trainer import Trainer, TrainingInterrupted

    if cfg.resume:
        output_dir = cfg.resume
        cfg, state = resume_config(cfg, list(HydraConfig.get().overrides.task))
        check_writable(output_dir, "resume")
    else:
        state = existing_run(cfg, output_dir) if cfg.train.auto_resume else None
    try:
        summary = Trainer(cfg, output_dir, resume=state).train()
    except TrainingInterrupted as stop:
        print(stop, file=sys.stderr)
        sys.exit(128 + stop.signum)
    print(format_summary(summary, output_dir))
    return summary


main = hydra.main(config_path="../conf", config_name="config", version_base="1.3")(train)

if __name__ == "__main__":
    main()
