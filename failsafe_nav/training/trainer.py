"""The training loop of every agent: TorchRL collector, the agent's learn step, logger, validation,
best weights, checkpoints and signals. What is specific to an algorithm lives in its agent
(``agents/``); the loop below is the same for all.

TorchRL's ``torchrl.trainers.Trainer`` is not used: its hooks own the replay buffer and the
optimiser step, which here belong to the agent (a replay buffer for DQN, none for PPO), and its
checkpointing does not hold the collector's mid-episode step or the env chain's filter state that
exact resume needs.
"""

from __future__ import annotations

import copy
import logging
import os
import signal
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.checkpoint import GlobalRNGState, StopOnSignal
from torchrl.collectors import Collector
from torchrl.record.loggers import get_logger
from tqdm import tqdm

from failsafe_nav.agents.base import agent_target, learning_agent_class, make_agent, whole_batches
from failsafe_nav.arguments import ConfigError, build_from
from failsafe_nav.evaluation import OUTCOMES, classify
from failsafe_nav.localisation.base import raise_if_nonfinite
from failsafe_nav.pipeline import resolve_device, run_parts, set_torch_threads
from failsafe_nav.reporting.printout import format_rates
from failsafe_nav.reporting.references import evaluate_with_references
from failsafe_nav.reporting.run_folder import BUDGETS, METRICS, evaluate_under
from failsafe_nav.training.checkpoint import BEST, save_checkpoint
from failsafe_nav.training.logs import plain_console_logs, truncate_csv_logs
from failsafe_nav.training.memory import check_device_memory, check_memory
from failsafe_nav.training.resume import finished_summary
from failsafe_nav.training.run_lock import SWEEP_PID_ENV, RunLock
from failsafe_nav.training.snapshot import env_state, load_env_state
from failsafe_nav.training.teacher import TEACHER_DROVE, Imitation, TeacherMixture
from failsafe_nav.training.validation import Validation

log = logging.getLogger(__name__)

VALIDATION_SCALARS = (
    "success_rate",
    "collision_rate",
    "lost_rate",
    "timeout_rate",
    "false_goal_rate",
    "mean_return",
    "position_error_rmse",
)


class TrainingInterrupted(Exception):
    """Training stopped on a signal after writing a checkpoint that ``resume=`` continues from."""

    def __init__(self, signum: int, frames: int, run_dir: Path):
        self.signum, self.frames, self.run_dir = signum, frames, run_dir
        super().__init__(
            f"interrupted by {signal.Signals(signum).name} at {frames} frames; checkpoint written, "
            f"continue with: python -m failsafe_nav.train resume={run_dir}"
        )


def check_transitions(data: TensorDictBase) -> None:
    """Refuse transitions with NaN or Inf before the agent stores or learns from them."""
    for key in ("observation", ("next", "observation"), ("next", "reward")):
        if not bool(torch.isfinite(data.get(key)).all()):
            raise FloatingPointError(f"non-finite {key!r} in a collected batch: refusing to store it or learn from it")


def episode_stats(data: TensorDictBase) -> dict[str, torch.Tensor]:
    """Per-episode values of the episodes that ended in a flat batch of transitions."""
    final = data["next"][data["next", "done"].squeeze(-1)]
    outcome = classify(final)
    return {
        "return": final["episode_reward"].squeeze(-1),
        "length": final["step_count"].squeeze(-1).float(),
        **{name: (outcome == i).float() for i, name in enumerate(OUTCOMES)},
    }


class Trainer:
    """Trains the agent ``cfg.agent`` selects and writes everything under ``output_dir``:
    ``logs/`` (TorchRL logger), ``checkpoints/latest.pt`` (the last state, to resume from),
    ``checkpoints/best.pt`` (the weights with the best validation success), ``config.yaml`` and
    the held-out evaluation of :func:`~failsafe_nav.reporting.run_folder.evaluate_to_dir`
    (``metrics.json``, ``episodes.csv``, ``trajectories.npz``, ``recordings/``), repeated under
    every localiser of ``eval.under`` in ``eval_under/<name>/``.

    Validation episodes (``train.validation_seed``) pick the weights; ``metrics.json`` reports them on
    held-out episodes (``eval.seed``), so the selection does not flatter the figures.

    ``latest.pt`` holds everything needed to continue exactly (``resume``): the agent's weights and
    its own state (for DQN: target network, optimiser, exploration, the replay buffer), counters,
    the runtime state of every env and of the collector mid-episode, RNG states and the validation
    history. SIGINT and SIGTERM write it at the end of the current batch and stop.
    """

    def __init__(self, cfg: DictConfig, output_dir: str | Path, resume: dict | None = None):
        learning_agent_class(cfg.agent)  # an oracle planner or a non-agent class: refused in one line
        self.parts = parts = run_parts(cfg)  # every class the run builds, resolved once
        check_memory(cfg, run=parts)
        self.cfg = cfg
        self.output_dir = Path(output_dir)
        self.lock = RunLock(self.output_dir).acquire()  # one writer per run dir (released after train())
        plain_console_logs()  # no colour codes where the console is a file
        # a job whose parent is its sweep's process (joblib's workers; not submitit's or a cluster's,
        # whose own runner is the parent): stop, with a checkpoint, once that process is gone
        sweep = int(os.environ.get(SWEEP_PID_ENV, "0"))
        self.sweep_parent = sweep if sweep and os.getppid() == sweep else None
        set_torch_threads(cfg.train.num_threads)
        torch.manual_seed(cfg.seed)
        self.device = resolve_device(cfg.device)
        if cfg.train.cudagraph_policy and self.device.type != "cuda":
            raise ConfigError(f"train.cudagraph_policy=true needs a CUDA device, not device={cfg.device}")
        check_device_memory(cfg, self.device)
        self.env = parts.env(seed=cfg.seed, device=self.device, training=True)
        self.validation = Validation(parts, cfg, self.device)  # the mix's episodes, or each family's
        self.agent = make_agent(cfg.agent, self.env, self.device, parts.agent_class)  # sized from the chain's specs
        # a privileged teacher labels the states the student visits (DAgger; training/teacher.py): it
        # reads this env's true map, and never the validation or evaluation envs
        self.teacher = build_from(cfg.teacher) if cfg.get("teacher") else None
        self.imitation: Imitation | None = None  # the teacher's term in the agent's loss
        if self.teacher is not None:
            self.imitation = Imitation(self.teacher, self.agent)
            self.agent.add_loss_term(self.imitation)
            self.teacher.policy.bind(self.env)
        self.best: dict | None = None
        self.validated_at = -1
        self.frames = self.episodes = self.updates = self.batches = 0
        self.elapsed = 0.0
        self.window: dict[str, list[torch.Tensor]] = self._empty_window()
        self.learnt: list[dict[str, torch.Tensor]] = []
        self.collector: Collector | None = None
        self._resume = resume
        # SIGINT/SIGTERM: a checkpoint at the end of the batch, then stop; a second one stops at once
        self.stop = StopOnSignal(on_request=self._log_stop_request)
        if resume is not None:
            self._load_counters(resume)
            if self.cfg.logger.backend == "csv":
                truncate_csv_logs(self.output_dir / "logs", self.frames)
        self.logger = None
        if cfg.logger.backend != "none":
            self.logger = get_logger(
                cfg.logger.backend, logger_name=str(self.output_dir / "logs"), experiment_name="train"
            )
        (self.output_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg))

    @staticmethod
    def _empty_window() -> dict[str, list[torch.Tensor]]:
        return {key: [] for key in ("return", "length", *OUTCOMES)}

    # -- checkpoints -----------------------------------------------------------------------
    def checkpoint_state(self, full: bool = False, finished: bool = False) -> dict:
        state = {
            "config": OmegaConf.to_container(self.cfg, resolve=True),
            "agent_class": agent_target(self.cfg.agent),
            "actor": self.agent.actor.state_dict(),
            "frames": self.frames,
            "episodes": self.episodes,
            "updates": self.updates,
        }
        if full:
            state["agent"] = self.agent.state_dict(finished=finished)
            if self.imitation is not None:
                state["teacher"] = self.imitation.state_dict()
            state["resume"] = {
                "batches": self.batches,
                "elapsed": self.elapsed,
                "best": self.best,
                "validated_at": self.validated_at,
                "window": self.window,
                "learnt": self.learnt,
                "rng": GlobalRNGState().state_dict(),
                "env": env_state(self.env),
                "carrier": carrier.clone()
                if (carrier := getattr(self.collector, "_carrier", None)) is not None
                else None,
            }
        return state

    def save(self, finished: bool = False) -> Path:
        """Write the full resumable state to ``checkpoints/latest.pt`` (atomically); ``finished``
        lets the agent leave out what only an unfinished run needs (DQN's replay buffer, unless
        ``agent.keep_replay_buffer``)."""
        return save_checkpoint(self.checkpoint_state(full=True, finished=finished), self.output_dir)

    def _load_counters(self, state: dict) -> None:
        self.agent.actor.load_state_dict(state["actor"])
        # a finished run started again trains no further: what its checkpoint left out does not matter
        self.agent.continues_training = state["frames"] < self.planned_frames
        self.agent.load_state_dict(state["agent"])
        if self.imitation is not None:  # before the term had its own entry, ADVISOR's actor was the agent's
            self.imitation.load_state_dict(state.get("teacher", state["agent"]))
        self.frames, self.episodes, self.updates = state["frames"], state["episodes"], state["updates"]
        extra = state["resume"]
        self.batches, self.elapsed, self.best = extra["batches"], extra["elapsed"], extra["best"]
        self.validated_at, self.window, self.learnt = extra["validated_at"], extra["window"], extra["learnt"]

    def _continue_collection(self, collector: Collector) -> None:
        """Put the envs, the collector's current step and the RNGs where the checkpoint left them.

        TorchRL's Collector keeps the step it continues from in ``_carrier`` and offers no public
        way to read or set it (its ``state_dict`` holds the env and policy, not the step); without it
        a resumed run would reset every env and differ from an uninterrupted one.
        """
        extra = self._resume["resume"]
        load_env_state(self.env, extra["env"])
        if extra["carrier"] is not None:
            collector._carrier = extra["carrier"].to(self.device)
        GlobalRNGState().load_state_dict(extra["rng"])

    # -- signals ---------------------------------------------------------------------------
    @staticmethod
    def _log_stop_request(signal_name: str) -> None:
        log.warning("%s received: writing a checkpoint after this batch (again to stop at once)", signal_name)

    def request_stop(self, signum: int = signal.SIGINT, frame=None) -> None:
        """What a signal does (see :attr:`stop`): stop after the current batch, with a checkpoint."""
        self.stop(signum, frame)

    @property
    def stop_requested(self) -> bool:
        return self.stop.requested

    def orphaned(self) -> bool:
        """This sweep job's parent, the sweep process, has died (``kill -9``): its workers must not
        train on beside the sweep started again."""
        return self.sweep_parent is not None and os.getppid() != self.sweep_parent

    def evaluate(self) -> dict:
        """Greedy evaluation on the validation episodes (``train.validation_seed``; per family with
        ``train.select_by``): the summary and its ``score`` (training/validation.py)."""
        self.agent.actor.eval()
        summary = self.validation.run(self.agent.actor)
        self.agent.actor.train()
        return summary

    def final_evaluation(self, extra: dict, output_dir: Path | None = None) -> dict:
        """The held-out evaluation of the current weights into the run dir (and ``eval_under/``),
        or into ``output_dir``."""
        output_dir = self.output_dir if output_dir is None else output_dir
        self.agent.actor.eval()
        under = evaluate_under(self.cfg, self.agent.actor, output_dir, self.device)
        if under:
            extra = {**extra, "under": under}
        summary = evaluate_with_references(self.cfg, self.agent.actor, output_dir, self.device, extra, self.parts)
        self.agent.actor.train()
        return summary

    def summary_extra(self) -> dict:
        """What metrics.json says about the training behind the weights it evaluates."""
        keep_best = self.cfg.train.keep_best
        return {
            "selected_frames": self.best["frames"] if keep_best else self.frames,
            "validation_success_rate": self.best["score"][0],  # the mix's, or the worst or mean family's
            "selected_by": self.cfg.train.select_by,
            "train_frames": self.frames,
            "train_episodes": self.episodes,
            "train_seconds": self.elapsed,
            "train_frames_per_s": self.frames / max(self.elapsed, 1e-9),
        }

    def evaluate_budget(self, budget: int) -> dict:
        """``train.evaluate_at_frames``: the held-out evaluation that a run of
        ``train.total_frames=budget`` would write (a validation now, at the batch that reaches it, and
        the weights kept so far, saved there as ``checkpoints/best.pt``), into ``budgets/<budget>/``.
        Training goes on from the same weights and RNG states, so the rest of the run is the run
        without it."""
        if self.validated_at != self.frames:
            self.validate()
        rng, current = GlobalRNGState().state_dict(), copy.deepcopy(self.agent.actor.state_dict())
        if self.cfg.train.keep_best:
            self.agent.actor.load_state_dict(self.best["actor"])
        folder = self.output_dir / BUDGETS / str(budget)
        # the weights it evaluates, as best.pt (evaluate checkpoint=RUN/budgets/<budget> reads them)
        save_checkpoint(self.checkpoint_state(), folder, BEST)
        summary = self.final_evaluation(self.summary_extra(), folder)
        self.agent.actor.load_state_dict(current)
        GlobalRNGState().load_state_dict(rng)
        log.info("budget %d frames (at %d): held-out evaluation in %s", budget, self.frames, folder)
        return summary

    def validate(self) -> dict[str, float]:
        """Evaluate on the validation episodes, log it, and keep the best weights so far."""
        summary = self.evaluate()
        self.validated_at = self.frames
        if self.logger is not None:
            for key in VALIDATION_SCALARS:
                self.logger.log_scalar(f"eval/{key}", summary[key], step=self.frames)
            for name, family in summary.get("families", {}).items():  # the learning curve of each family
                for key, value in family.items():
                    self.logger.log_scalar(f"eval/family/{name}/{key}", value, step=self.frames)
        score = summary["score"]
        if self.best is None or score > self.best["score"]:
            self.best = {"score": score, "frames": self.frames, "actor": copy.deepcopy(self.agent.actor.state_dict())}
            save_checkpoint({**self.checkpoint_state(), "actor": self.best["actor"]}, self.output_dir, BEST)
        log.info("validation at %d frames: %s", self.frames, format_rates(summary))
        return summary

    def _log(self, window: dict[str, list[torch.Tensor]], learnt: list[dict], fps: float) -> dict[str, float]:
        scalars = {"frames_per_s": fps, "episodes": self.episodes, "updates": self.updates, **self.agent.scalars()}
        for key in dict.fromkeys(k for values in learnt for k in values):
            scalars[key] = float(torch.stack([values[key] for values in learnt if key in values]).mean())
        if window["return"]:
            for key, values in window.items():
                scalars[f"episode_{key}" if key in ("return", "length") else f"{key}_rate"] = float(
                    torch.cat(values).mean()
                )
        if self.logger is not None:
            for key, value in scalars.items():
                self.logger.log_scalar(f"train/{key}", value, step=self.frames)
        return scalars

    def step(self, data: TensorDictBase) -> None:
        """One collector batch (envs x steps): episode statistics, the guards, the agent's learning."""
        self.frames += data.numel()
        self.batches += 1
        stats = episode_stats(data.reshape(-1))
        self.episodes += len(stats["return"])
        for key, value in stats.items():
            self.window[key].append(value)
        raise_if_nonfinite(self.env)  # what the localiser saw, named by key, before the agent learns from it
        check_transitions(data)
        learnt = self.agent.learn(data, self.frames)
        if self.teacher is not None:  # the schedules are functions of the frames: a resume continues them exactly
            self.mixture.beta = self.teacher.beta(self.frames)
            learnt = {
                **learnt,
                "teacher_agreement": self.imitation.agreement(data),
                "teacher_beta": torch.tensor(self.mixture.beta),
                "teacher_drove": data.get(TEACHER_DROVE).float().mean(),
            }
        if learnt:
            self.learnt.append(learnt)
            self.updates += 1

    def train(self) -> dict[str, float]:
        """Train to ``train.total_frames``, then evaluate on the held-out episodes; the run dir's lock
        is released at the end, whatever happens."""
        try:
            return self._train()
        finally:
            self.lock.release()

    @property
    def planned_frames(self) -> int:
        """``train.total_frames`` rounded up to whole collector batches: where training stops."""
        return whole_batches(self.cfg.train.total_frames, self.cfg.train.frames_per_batch)

    def collector_kwargs(self) -> dict:
        """The agent's extra collector arguments; with a teacher, no uniformly random first frames:
        the DAgger mixture drives from the first frame (a random action carries no label), and
        learning still waits for the agent's ``init_random_frames``."""
        kwargs = self.agent.collector_kwargs(self.frames, self.cfg.train.frames_per_batch)
        if self.teacher is not None:
            kwargs.pop("init_random_frames", None)
        return kwargs

    def _train(self) -> dict[str, float]:
        cfg = self.cfg.train
        total = self.planned_frames
        if self.frames >= total:
            stored = finished_summary(self.output_dir, self.frames)
            if stored is not None:
                log.info(
                    "the run finished at %d frames and its %s stands: nothing to train or evaluate",
                    self.frames,
                    METRICS,
                )
                return stored
            log.info(
                "the checkpoint is at %d frames, train.total_frames=%d: nothing left", self.frames, cfg.total_frames
            )
        policy = self.agent.policy
        if self.teacher is not None:
            policy = self.mixture = TeacherMixture(policy, self.teacher, self.teacher.beta(self.frames))
        self.collector = collector = Collector(
            self.env,
            policy,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=max(total - self.frames, cfg.frames_per_batch),
            device=self.device,
            # the agent's env transforms are in the chain already (make_env), for evaluation as well
            auto_register_policy_transforms=False,
            compile_policy=cfg.compile_policy or None,
            cudagraph_policy=cfg.cudagraph_policy or None,
            no_cuda_sync=cfg.no_cuda_sync,
            **self.collector_kwargs(),
        )
        if self._resume is not None:
            self._continue_collection(collector)
        every_eval, every_checkpoint = cfg.validation_every_frames, cfg.checkpoint_every_frames
        next_eval = (self.frames // every_eval + 1) * every_eval if every_eval else None
        next_checkpoint = (self.frames // every_checkpoint + 1) * every_checkpoint if every_checkpoint else None
        # the budgets still ahead (one that the last batch reaches is the run's own end)
        budgets = sorted(
            f for f in set(cfg.evaluate_at_frames) if self.frames < f and whole_batches(f, cfg.frames_per_batch) < total
        )
        # the whole batches it trains (its total), shown on a terminal only (disable=None: no
        # carriage-return updates in a log file)
        shown = None if cfg.progress_bar else True
        bar = tqdm(total=total, initial=self.frames, disable=shown, unit="frame", dynamic_ncols=True)
        started, last_log, last_frames = time.perf_counter() - self.elapsed, time.perf_counter(), self.frames
        with self.stop:  # SIGINT/SIGTERM handlers (main thread only) while collecting
            try:
                for data in collector if self.frames < total else ():
                    self.step(data)
                    bar.update(data.numel())
                    if self.batches % cfg.log_every_batches == 0:
                        now = time.perf_counter()
                        scalars = self._log(self.window, self.learnt, (self.frames - last_frames) / (now - last_log))
                        last_log, last_frames = now, self.frames
                        if "success_rate" in scalars:
                            bar.set_postfix(
                                success=f"{scalars['success_rate']:.2f}",
                                ret=f"{scalars['episode_return']:.0f}",
                            )
                        self.window, self.learnt = self._empty_window(), []
                    if next_eval is not None and self.frames >= next_eval:
                        self.validate()
                        next_eval += every_eval
                    self.elapsed = time.perf_counter() - started
                    while budgets and self.frames >= budgets[0]:
                        self.evaluate_budget(budgets.pop(0))
                    if next_checkpoint is not None and self.frames >= next_checkpoint:
                        self.save()
                        next_checkpoint += every_checkpoint
                    if self.stop.requested:
                        self.save()
                        raise TrainingInterrupted(signal.Signals[self.stop.signal_name], self.frames, self.output_dir)
                    if self.orphaned():
                        log.warning("the sweep process that started this job is gone: stopping with a checkpoint")
                        self.save()
                        raise TrainingInterrupted(signal.SIGHUP, self.frames, self.output_dir)
                # before the collector shuts down (it holds the envs' current step)
                self.save(finished=self.frames >= total)
            finally:
                bar.close()
                collector.shutdown()
        if self.validated_at != self.frames:
            self.validate()
        if cfg.keep_best:
            self.agent.actor.load_state_dict(self.best["actor"])
        return self.final_evaluation(self.summary_extra())
