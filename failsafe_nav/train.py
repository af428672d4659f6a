"""``python -m failsafe_nav.train [overrides]``: train a DQN navigator (Hydra entry point)."""

from __future__ import annotations

import logging
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from failsafe_nav.config import ConfigError, validate

log = logging.getLogger(__name__)


def format_summary(summary: dict, output_dir: str) -> str:
    rates = "  ".join(f"{k.removesuffix('_rate')} {summary[k]:.1%}" for k in ("success_rate", "collision_rate", "lost_rate", "false_goal_rate", "timeout_rate"))
    return (
        f"evaluation over {summary['episodes']} held-out seeded episodes (weights of frame "
        f"{summary['selected_frames']}, validation success {summary['validation_success_rate']:.1%}): {rates}\n"
        f"mean return {summary['mean_return']:.1f}, mean length {summary['mean_length']:.1f} steps, "
        f"SPL {summary['spl']:.3f}, position RMSE {summary['position_error_rmse']:.3f} m\n"
        f"trained {summary['train_frames']} frames in {summary['train_seconds']:.0f} s "
        f"({summary['train_frames_per_s']:.0f} frames/s)\n"
        f"outputs: {output_dir} (metrics.json, checkpoints/latest.pt, logs/)"
    )


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    try:
        validate(cfg)
    except ConfigError as err:
        print(f"config error: {err}", file=sys.stderr)
        sys.exit(2)
    from failsafe_nav.training.trainer import Trainer

    output_dir = HydraConfig.get().runtime.output_dir
    summary = Trainer(cfg, output_dir).train()
    print(format_summary(summary, output_dir))
    return summary


if __name__ == "__main__":
    main()
