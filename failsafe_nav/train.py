"""``python -m failsafe_nav.train [overrides]``: train a DQN navigator (Hydra entry point)."""

from __future__ import annotations

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from failsafe_nav.cli import CheckpointError, check_writable, hydra_task

# what resume= may change; everything else continues with the run's own config
RESUMABLE_OVERRIDES = ("train.total_frames", "train.progress_bar")


def format_summary(summary: dict, output_dir: str) -> str:
    rates = "  ".join(f"{k.removesuffix('_rate')} {summary[k]:.1%}" for k in ("success_rate", "collision_rate", "lost_rate", "false_goal_rate", "timeout_rate"))
    lines = [
        f"evaluation over {summary['episodes']} held-out seeded episodes (weights of frame "
        f"{summary['selected_frames']}, validation success {summary['validation_success_rate']:.1%}): {rates}",
        f"mean return {summary['mean_return']:.1f}, mean length {summary['mean_length']:.1f} steps, "
        f"SPL {summary['spl']:.3f}, position RMSE {summary['position_error_rmse']:.3f} m",
    ]
    for name, under in summary.get("under", {}).items():
        lines.append(f"under {name}: success {under['success_rate']:.1%}, collision {under['collision_rate']:.1%}, "
                     f"lost {under['lost_rate']:.1%}, position RMSE {under['position_error_rmse']:.3f} m")
    lines += [
        f"trained {summary['train_frames']} frames in {summary['train_seconds']:.0f} s "
        f"({summary['train_frames_per_s']:.0f} frames/s)",
        f"outputs: {output_dir} (metrics.json, episodes.csv, recordings/, checkpoints/, logs/)",
    ]
    return "\n".join(lines)


def resume_config(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, dict]:
    """The config and full checkpoint of the run dir ``cfg.resume``, with the few overrides that
    may change on resume applied; any other override is an error."""
    from failsafe_nav.pipeline import resolve_device
    from failsafe_nav.training.checkpoint import LATEST, load_checkpoint

    given = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") != "resume"]
    refused = [o for o in given if o.split("=", 1)[0] not in RESUMABLE_OVERRIDES]
    if refused:
        raise CheckpointError(f"resume={cfg.resume} continues that run's own config; only {', '.join(RESUMABLE_OVERRIDES)} "
                              f"may change (got {' '.join(refused)})")
    try:
        state = load_checkpoint(cfg.resume, "cpu", prefer=LATEST)
    except (FileNotFoundError, RuntimeError, EOFError) as err:
        raise CheckpointError(f"resume={cfg.resume}: {err}") from None
    if "resume" not in state:
        raise CheckpointError(f"resume={cfg.resume}: its latest.pt holds weights only, not a resumable training state")
    saved = OmegaConf.create(state["config"])
    for key in RESUMABLE_OVERRIDES:
        if any(o.split("=", 1)[0] == key for o in given):
            OmegaConf.update(saved, key, OmegaConf.select(cfg, key))
    device = resolve_device(saved.device)
    if device.type != "cpu":
        state = load_checkpoint(cfg.resume, device, prefer=LATEST)
    return saved, state


@hydra_task
def train(cfg: DictConfig, output_dir: str) -> dict:
    from failsafe_nav.training.trainer import Trainer, TrainingInterrupted

    state = None
    if cfg.resume:
        run_dir = cfg.resume
        cfg, state = resume_config(cfg, list(HydraConfig.get().overrides.task))
        check_writable(run_dir, "resume")
        output_dir = run_dir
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
