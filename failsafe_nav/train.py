"""``python -m failsafe_nav.train [overrides]``: train a navigator (agent=dqn|drqn|ppo; Hydra entry point).

``resume=RUN_DIR`` continues a run in place; a run whose output dir already holds its own
checkpoint (a requeued cluster job, the same sweep started again) continues from it
(``train.auto_resume``).
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from failsafe_nav.config.cli import hydra_main
from failsafe_nav.run_dirs import check_writable, written_outputs


def format_summary(summary: dict, output_dir: str) -> str:
    from failsafe_nav.reporting.printout import format_nees, format_rates, format_stop_rules  # (see train())
    from failsafe_nav.reporting.references import format_references

    rates = format_rates(summary)
    lines = [
        f"evaluation over {summary['episodes']} held-out seeded episodes (weights of frame "
        f"{summary['selected_frames']}, validation success {summary['validation_success_rate']:.1%}): {rates}",
        f"mean return {summary['mean_return']:.1f}, mean length {summary['mean_length']:.1f} steps, "
        f"SPL {summary['spl']:.3f}, {format_nees(summary)}",
    ]
    if "stop_rules" in summary:
        lines.append(format_stop_rules(summary["stop_rules"]))
    if summary.get("references"):
        lines.append(format_references(summary["references"]))
    for name, under in summary.get("under", {}).items():
        lines.append(
            f"under {name}: {format_rates(under, ('success', 'collision', 'lost'), ', ')}, {format_nees(under)}"
        )
    lines += [
        f"trained {summary['train_frames']} frames in {summary['train_seconds']:.0f} s "
        f"({summary['train_frames_per_s']:.0f} frames/s)",
        f"outputs: {output_dir} ({', '.join(written_outputs(output_dir))})",
    ]
    return "\n".join(lines)


def update_latest_link(output_dir: str | Path, name: str | None = "latest") -> Path | None:
    """Point ``outputs/<name>`` (``train.latest_link``) at a finished run whose dir lies under
    ``./outputs/`` (the default ``hydra.run.dir``), so ``load_policy("outputs/latest")`` finds the
    newest run; None otherwise, or where ``name`` is None."""
    outputs = Path.cwd() / "outputs"
    run_dir = Path(output_dir).absolute()
    if name is None or outputs not in run_dir.parents:
        return None
    link = outputs / name
    try:
        staged = outputs / f".{name}.{os.getpid()}"
        staged.unlink(missing_ok=True)
        staged.symlink_to(run_dir.relative_to(outputs), target_is_directory=True)
        staged.replace(link)  # atomic: a reader sees the old run or the new one
    except OSError:
        return None
    return link


def train(cfg: DictConfig, output_dir: str) -> dict:
    # imported here, not at the top: they import torch, which --help, tab completion and a config
    # error must not wait for (docs/performance.md, start-up)
    from failsafe_nav.training.resume import existing_run, resume_config
    from failsafe_nav.training.run_lock import RunLock
    from failsafe_nav.training.trainer import Trainer, TrainingInterrupted

    if cfg.resume:
        output_dir = cfg.resume
        check_writable(output_dir, "resume")
        # before reading its checkpoint: no second writer (a dir that does not exist is refused by
        # resume_config in one line, and never created)
        lock = RunLock(output_dir).acquire() if Path(output_dir).is_dir() else None
        cfg, state = resume_config(cfg, list(HydraConfig.get().overrides.task))
    else:
        lock = RunLock(output_dir).acquire()
        state = existing_run(cfg, output_dir) if cfg.train.auto_resume else None
    if state is not None:
        print(f"continuing from frame {state['frames']} of {output_dir}", flush=True)
    try:
        summary = Trainer(cfg, output_dir, resume=state).train()
    except TrainingInterrupted as stop:
        print(stop, file=sys.stderr, flush=True)
        if lock is not None:
            lock.release()
        if stop.signum == signal.SIGHUP:  # an orphaned sweep worker: no one waits for its result
            os._exit(128 + stop.signum)
        sys.exit(128 + stop.signum)
    finally:
        if lock is not None:
            lock.release()
    print(format_summary(summary, output_dir))
    link = cfg.train.latest_link
    if HydraConfig.get().mode != RunMode.MULTIRUN and update_latest_link(output_dir, link):
        print(f"outputs/{link} -> {output_dir}")
    return summary


main = hydra_main("config")(train)

if __name__ == "__main__":
    main()
