"""What the commands do once Hydra has composed their config: ``python -m failsafe_nav.train``
(:func:`train_command`) and ``python -m failsafe_nav.evaluate`` (:func:`evaluate_command`). The
command modules stay thin (compose, then one call here), so that ``--help``, tab completion and a
config error never import torch."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import torch
from omegaconf import DictConfig

from failsafe_nav.arguments import CheckpointError, import_class
from failsafe_nav.capabilities import is_planner
from failsafe_nav.config.overrides import override_root
from failsafe_nav.pipeline import resolve_device, set_torch_threads
from failsafe_nav.reporting.printout import format_nees, format_rates, format_stop_rules
from failsafe_nav.reporting.references import evaluate_with_references, format_references
from failsafe_nav.reporting.run_folder import evaluate_under
from failsafe_nav.run_dirs import check_writable, written_outputs
from failsafe_nav.training.loading import evaluation_config, load_for_evaluation
from failsafe_nav.training.logs import plain_console_logs
from failsafe_nav.training.resume import existing_run, resume_config
from failsafe_nav.training.run_lock import RunLock
from failsafe_nav.training.trainer import Trainer, TrainingInterrupted


def format_summary(summary: dict, output_dir: str) -> str:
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


def train_command(cfg: DictConfig, output_dir: str, overrides: list[str], multirun: bool = False) -> dict:
    """What ``python -m failsafe_nav.train`` does with its composed config: ``cfg`` trained into
    ``output_dir``, or continued (``resume=``, ``train.auto_resume``), the summary printed and
    ``outputs/latest`` moved. ``overrides``: the command's own (a resume checks them against the
    run's); ``multirun``: a sweep's job (no latest link). A signal stops it after a checkpoint, with
    exit status 128 + the signal's number."""
    if cfg.resume:
        output_dir = cfg.resume
        check_writable(output_dir, "resume")
        # before reading its checkpoint: no second writer (a dir that does not exist is refused by
        # resume_config in one line, and never created)
        lock = RunLock(output_dir).acquire() if Path(output_dir).is_dir() else None
        cfg, state = resume_config(cfg, overrides)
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
    if not multirun and update_latest_link(output_dir, link):
        print(f"outputs/{link} -> {output_dir}")
    return summary


def plans(agent: DictConfig) -> bool:
    """The agent option is a planner (an oracle or the seen-map planner): it needs no checkpoint."""
    target = agent.get("_target_")
    return bool(target) and is_planner(import_class(target, "agent"))


def evaluate_command(cfg: DictConfig, output_dir: str, overrides: list[str], searchpath: list[str]) -> dict:
    """What ``python -m failsafe_nav.evaluate`` does with its composed config: a planner, or the
    policy of ``cfg.checkpoint`` under its training run's config with the command's ``overrides`` on
    top (``searchpath``: the command's config search path), evaluated on the held-out episodes with
    the references into ``output_dir`` (one writer: its lock), and the summary printed."""
    lock = RunLock(output_dir).acquire()  # one evaluation writes this dir
    try:
        return evaluate_into(cfg, output_dir, overrides, searchpath)
    finally:
        lock.release()


def evaluate_into(cfg: DictConfig, output_dir: str, overrides: list[str], searchpath: list[str]) -> dict:
    plain_console_logs()  # no colour codes where the console is a file
    planner = plans(cfg.agent)
    if planner:
        if cfg.checkpoint:
            raise CheckpointError(f"agent={cfg.agent.name} is a planner and loads no checkpoint: drop checkpoint=")
    elif not cfg.checkpoint:
        raise CheckpointError(
            "checkpoint is required: python -m failsafe_nav.evaluate checkpoint=RUN_DIR_OR_CHECKPOINT_FILE "
            "(or agent=coastal_planner / shortest_planner / belief_planner, the oracle planners, or "
            "agent=seen_map_planner, without one)"
        )
    if not planner and not Path(cfg.checkpoint).exists():  # say only that, before reading anything beside it
        raise CheckpointError(f"checkpoint={cfg.checkpoint}: checkpoint {cfg.checkpoint} does not exist")
    cfg, inherited = (cfg, []) if planner else evaluation_config(cfg, overrides, searchpath)
    agent_given = any(override_root(o) == "agent" for o in overrides)
    device = resolve_device(cfg.device)
    set_torch_threads(cfg.train.num_threads)  # as in training, so the same episodes give the same numbers
    torch.manual_seed(cfg.seed)
    policy, extra, parts = load_for_evaluation(cfg, device, planner, agent_given)
    summary = evaluate_with_references(
        cfg, policy, output_dir, device, extra={**extra, "training_overrides": inherited}, parts=parts
    )
    # the same extra evaluations a training run ends with (eval.under, eval.maps; for a run dir, those
    # its overrides composed), so an evaluation dir reads like a run in a report
    evaluate_under(cfg, policy, output_dir, device)
    rates = format_rates(summary)
    print(
        f"{policy_label(extra)}{summary['episodes']} episodes: {rates}\n"
        f"{format_nees(summary)}; position error mean {summary['position_error_mean']:.3f} m, "
        f"max {summary['position_error_max']:.3f} m; heading RMSE {summary['heading_error_rmse']:.3f} rad\n"
        f"SPL {summary['spl']:.3f}; mean return {summary['mean_return']:.1f}\n"
        + (f"{format_stop_rules(summary['stop_rules'])}\n" if "stop_rules" in summary else "")
        + (f"{format_references(summary['references'])}\n" if summary.get("references") else "")
        + f"outputs: {output_dir} ({', '.join(written_outputs(output_dir))})"
    )
    return summary


def policy_label(extra: dict) -> str:
    """``ORACLE `` before an oracle planner's figures, ``REFERENCE `` before the seen-map planner's."""
    if not extra.get("planner"):
        return ""
    return "ORACLE " if extra["oracle"] else "REFERENCE "
