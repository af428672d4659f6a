"""The DQN training loop: TorchRL collector, replay buffer, loss, logger, periodic evaluation."""

from __future__ import annotations

import copy
import logging
import signal
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.checkpoint import GlobalRNGState, StopOnSignal
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.postprocs import MultiStep
from torchrl.record.loggers import get_logger
from tqdm import tqdm

from failsafe_nav.agents import make_dqn
from failsafe_nav.config.checks import ConfigError
from failsafe_nav.evaluation import OUTCOMES, classify, evaluate_policy
from failsafe_nav.evaluation.held_out import evaluate_to_dir, evaluate_under
from failsafe_nav.localisation.base import raise_if_nonfinite
from failsafe_nav.pipeline import make_env, resolve_device
from failsafe_nav.training.checkpoint import BEST, save_checkpoint
from failsafe_nav.training.logs import truncate_csv_logs
from failsafe_nav.training.memory import check_device_memory, check_memory
from failsafe_nav.training.snapshot import (
    env_state,
    load_env_state,
    load_replay_state,
    replay_state,
)

log = logging.getLogger(__name__)

REPLAY_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)


def n_step_transitions(data: TensorDictBase, multi_step: MultiStep) -> TensorDictBase:
    """n-step transitions of a (B, T) collector batch, with the terminal flags of the step each
    one now ends at.

    TorchRL's MultiStep sums the rewards and shifts ``next`` by ``steps_to_next_obs``, but it
    leaves ``next.done`` and ``next.terminated`` in place, so the up to n - 1 transitions before a
    terminal step would bootstrap from a terminal state. We gather those flags from the shifted
    step as well.
    """
    out = multi_step(data.select(*REPLAY_KEYS, ("collector", "mask"), strict=False))
    last = torch.arange(data.shape[-1], device=data.device) + out.get("steps_to_next_obs") - 1
    for key in ("done", "terminated"):
        out.set(("next", key), data.get(("next", key)).gather(-2, last[..., None]))
    return out


class TrainingInterrupted(Exception):
    """Training stopped on a signal after writing a checkpoint that ``resume=`` continues from."""

    def __init__(self, signum: int, frames: int, run_dir: Path):
        self.signum, self.frames, self.run_dir = signum, frames, run_dir
        super().__init__(
            f"interrupted by {signal.Signals(signum).name} at {frames} frames; checkpoint written, "
            f"continue with: python -m failsafe_nav.train resume={run_dir}"
        )


def check_transitions(data: TensorDictBase) -> None:
    """Refuse transitions with NaN or Inf before they reach the replay buffer."""
    for key in ("observation", ("next", "observation"), ("next", "reward")):
        if not bool(torch.isfinite(data.get(key)).all()):
            raise FloatingPointError(
                f"non-finite {key!r} in a collected batch: refusing to store it in the replay buffer"
            )


def whole_batches(frames: int, frames_per_batch: int) -> int:
    """``frames`` rounded up to whole collector batches."""
    return -(-frames // frames_per_batch) * frames_per_batch


def episode_stats(data: TensorDictBase) -> dict[str, torch.Tensor]:
    """Per-episode values of the episodes that ended in a flat batch of transitions."""
    final = data["next"][data["next", "done"].squeeze(-1)]
    outcome = classify(final)
    return {
        "return": final["episode_reward"].squeeze(-1),
        "length": final["step_count"].squeeze(-1).float(),
        **{name: (outcome == i).float() for i, name in enumerate(OUTCOMES)},
    }


class DQNTrainer:
    """Trains a DQN navigator for ``cfg`` and writes everything under ``output_dir``:
    ``logs/`` (TorchRL logger), ``checkpoints/latest.pt`` (the last state, to resume from),
    ``checkpoints/best.pt`` (the weights with the best validation success), ``config.yaml`` and
    the held-out evaluation of :func:`~failsafe_nav.evaluation.held_out.evaluate_to_dir`
    (``metrics.json``, ``episodes.csv``, ``trajectories.npz``, ``recordings/``), repeated under
    every localiser of ``eval.under`` in ``eval_under/<name>/``.

    Validation episodes (``train.validation_seed``) pick the weights; ``metrics.json`` reports them on
    held-out episodes (``eval.seed``), so the selection does not flatter the figures.

    ``latest.pt`` holds everything needed to continue exactly (``resume``): weights, target
    network, optimiser, exploration, counters, the runtime state of every env and of the
    collector mid-episode, RNG states, the replay buffer (``train.checkpoint_replay_buffer``) and
    the validation history. SIGINT and SIGTERM write it at the end of the current batch and stop.
    """

    def __init__(self, cfg: DictConfig, output_dir: str | Path, resume: dict | None = None):
        if "_target_" in cfg.agent:  # only the oracle planners have one; they plan, they do not learn
            raise ConfigError(
                f"agent={cfg.agent.name} is an oracle planner and needs no training: "
                f"python -m failsafe_nav.evaluate agent={cfg.agent.name} ..."
            )
        check_memory(cfg)
        self.cfg = cfg
        self.output_dir = Path(output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        if cfg.train.num_threads > 0:
            torch.set_num_threads(cfg.train.num_threads)
        torch.manual_seed(cfg.seed)
        self.device = resolve_device(cfg.device)
        check_device_memory(cfg, self.device)
        self.env = make_env(cfg, seed=cfg.seed, device=self.device)
        self.validation_env = make_env(
            cfg, num_envs=cfg.train.validation_episodes, seed=cfg.train.validation_seed, device=self.device
        )
        observation_size = self.env.observation_spec["observation"].shape[-1]
        self.agent = make_dqn(cfg.agent, observation_size, self.env.action_spec_unbatched, self.device)
        self.buffer = TensorDictReplayBuffer(
            storage=LazyTensorStorage(cfg.agent.buffer_size, device=self.device), batch_size=cfg.agent.batch_size
        )
        n_steps = cfg.agent.n_steps
        self.multi_step = MultiStep(gamma=cfg.agent.gamma, n_steps=n_steps).to(self.device) if n_steps > 1 else None
        self.replay_keys = REPLAY_KEYS + (("steps_to_next_obs",) if self.multi_step is not None else ())
        self.best: dict | None = None
        self.validated_at = -1
        self.frames = self.episodes = self.updates = self.batches = 0
        self.elapsed = 0.0
        self.window: dict[str, list[torch.Tensor]] = self._empty_window()
        self.losses: list[torch.Tensor] = []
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
    def checkpoint_state(self, full: bool = False, replay: bool = True) -> dict:
        state = {
            "config": OmegaConf.to_container(self.cfg, resolve=True),
            "actor": self.agent.actor.state_dict(),
            "agent": self.agent.state_dict(),
            "frames": self.frames,
            "episodes": self.episodes,
            "updates": self.updates,
        }
        if full:
            state["resume"] = {
                "batches": self.batches,
                "elapsed": self.elapsed,
                "best": self.best,
                "validated_at": self.validated_at,
                "window": self.window,
                "losses": self.losses,
                "rng": GlobalRNGState().state_dict(),
                "env": env_state(self.env),
                "carrier": carrier.clone()
                if (carrier := getattr(self.collector, "_carrier", None)) is not None
                else None,
                "replay": replay_state(self.buffer) if replay and self.cfg.train.checkpoint_replay_buffer else None,
            }
        return state

    def save(self, replay: bool = True) -> Path:
        """Write the full resumable state to ``checkpoints/latest.pt`` (atomically); ``replay=False``
        leaves the replay buffer out (a resumed run then refills it)."""
        return save_checkpoint(self.checkpoint_state(full=True, replay=replay), self.output_dir)

    def _load_counters(self, state: dict) -> None:
        self.agent.load_state_dict(state["agent"])
        self.frames, self.episodes, self.updates = state["frames"], state["episodes"], state["updates"]
        extra = state["resume"]
        self.batches, self.elapsed, self.best = extra["batches"], extra["elapsed"], extra["best"]
        self.validated_at, self.window, self.losses = extra["validated_at"], extra["window"], extra["losses"]
        if extra["replay"] is not None:
            load_replay_state(self.buffer, extra["replay"])
        elif self.frames:
            log.warning(
                "the checkpoint holds no replay buffer (train.keep_replay_buffer / train.checkpoint_replay_buffer "
                "were false): the continued run refills it, so it is not the run an uninterrupted one would be"
            )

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

    def evaluate(self) -> dict[str, float]:
        """Greedy evaluation on the validation episodes (``train.validation_seed``)."""
        self.agent.actor.eval()
        summary, _ = evaluate_policy(
            self.validation_env, self.agent.actor, self.cfg.train.validation_seed, self.cfg.env.max_steps
        )
        self.agent.actor.train()
        return summary

    def final_evaluation(self, extra: dict) -> dict:
        """The held-out evaluation of the current weights into the run dir (and ``eval_under/``)."""
        self.agent.actor.eval()
        under = evaluate_under(self.cfg, self.agent.actor, self.output_dir, self.device)
        if under:
            extra = {**extra, "under": under}
        summary = evaluate_to_dir(self.cfg, self.agent.actor, self.output_dir, self.device, extra)
        self.agent.actor.train()
        return summary

    def validate(self) -> dict[str, float]:
        """Evaluate on the validation episodes, log it, and keep the best weights so far."""
        summary = self.evaluate()
        self.validated_at = self.frames
        if self.logger is not None:
            for key in (
                "success_rate",
                "collision_rate",
                "lost_rate",
                "timeout_rate",
                "mean_return",
                "position_error_rmse",
            ):
                self.logger.log_scalar(f"eval/{key}", summary[key], step=self.frames)
        score = (summary["success_rate"], summary["mean_return"])
        if self.best is None or score > self.best["score"]:
            self.best = {"score": score, "frames": self.frames, "actor": copy.deepcopy(self.agent.actor.state_dict())}
            save_checkpoint({**self.checkpoint_state(), "actor": self.best["actor"]}, self.output_dir, BEST)
        log.info(
            "validation at %d frames: success %.2f collision %.2f lost %.2f timeout %.2f",
            self.frames,
            summary["success_rate"],
            summary["collision_rate"],
            summary["lost_rate"],
            summary["timeout_rate"],
        )
        return summary

    def _log(self, window: dict[str, list[torch.Tensor]], losses: list[torch.Tensor], fps: float) -> dict[str, float]:
        scalars = {"frames_per_s": fps, "epsilon": float(self.agent.exploration.eps), "episodes": self.episodes}
        if losses:
            scalars["loss"] = float(torch.stack(losses).mean())
        if window["return"]:
            for key, values in window.items():
                scalars[f"episode_{key}" if key in ("return", "length") else f"{key}_rate"] = float(
                    torch.cat(values).mean()
                )
        if self.logger is not None:
            for key, value in scalars.items():
                self.logger.log_scalar(f"train/{key}", value, step=self.frames)
        return scalars

    def train(self) -> dict[str, float]:
        cfg = self.cfg.train
        total = whole_batches(cfg.total_frames, cfg.frames_per_batch)
        if self.frames >= total:
            log.info(
                "the checkpoint is at %d frames, train.total_frames=%d: nothing left to train",
                self.frames,
                cfg.total_frames,
            )
        self.collector = collector = Collector(
            self.env,
            self.agent.policy,
            frames_per_batch=cfg.frames_per_batch,
            total_frames=max(total - self.frames, cfg.frames_per_batch),
            init_random_frames=max(whole_batches(cfg.init_random_frames, cfg.frames_per_batch) - self.frames, 0),
            device=self.device,
            auto_register_policy_transforms=False,
        )
        if self._resume is not None:
            self._continue_collection(collector)
        every_eval, every_checkpoint = cfg.validation_every_frames, cfg.checkpoint_every_frames
        next_eval = (self.frames // every_eval + 1) * every_eval if every_eval else None
        next_checkpoint = (self.frames // every_checkpoint + 1) * every_checkpoint if every_checkpoint else None
        bar = tqdm(
            total=cfg.total_frames, initial=self.frames, disable=not cfg.progress_bar, unit="frame", dynamic_ncols=True
        )
        started, last_log, last_frames = time.perf_counter() - self.elapsed, time.perf_counter(), self.frames
        scale = self.cfg.agent.reward_scale
        with self.stop:  # SIGINT/SIGTERM handlers (main thread only) while collecting
            try:
                for data in collector if self.frames < total else ():
                    self.frames += data.numel()
                    self.batches += 1
                    stats = episode_stats(data.reshape(-1))
                    self.episodes += len(stats["return"])
                    for key, value in stats.items():
                        self.window[key].append(value)
                    if self.multi_step is not None:
                        # n-step targets within the batch; steps_to_next_obs tells the loss gamma ** n
                        data = n_step_transitions(data, self.multi_step)
                    data = data.reshape(-1)
                    raise_if_nonfinite(self.env)  # what the localiser saw, named by key, before the buffer
                    check_transitions(data)
                    self.buffer.extend(data.select(*self.replay_keys))
                    self.agent.exploration.step(data.numel())
                    if self.frames >= cfg.init_random_frames:
                        for _ in range(cfg.updates_per_batch):
                            sample = self.buffer.sample()
                            sample.set(("next", "reward"), sample.get(("next", "reward")) * scale)
                            self.losses.append(self.agent.update(sample)["loss"])
                            self.updates += 1
                    bar.update(data.numel())
                    if self.batches % cfg.log_every_batches == 0:
                        now = time.perf_counter()
                        scalars = self._log(self.window, self.losses, (self.frames - last_frames) / (now - last_log))
                        last_log, last_frames = now, self.frames
                        if "success_rate" in scalars:
                            bar.set_postfix(
                                success=f"{scalars['success_rate']:.2f}",
                                ret=f"{scalars['episode_return']:.0f}",
                                eps=f"{scalars['epsilon']:.2f}",
                            )
                        self.window, self.losses = self._empty_window(), []
                    if next_eval is not None and self.frames >= next_eval:
                        self.validate()
                        next_eval += every_eval
                    self.elapsed = time.perf_counter() - started
                    if next_checkpoint is not None and self.frames >= next_checkpoint:
                        self.save()
                        next_checkpoint += every_checkpoint
                    if self.stop.requested:
                        self.save()
                        raise TrainingInterrupted(signal.Signals[self.stop.signal_name], self.frames, self.output_dir)
                # before the collector shuts down (it holds the envs' current step); a finished run keeps
                # its replay buffer only with train.keep_replay_buffer (to train it longer, exactly)
                self.save(replay=cfg.keep_replay_buffer or self.frames < total)
            finally:
                bar.close()
                collector.shutdown()
        if self.validated_at != self.frames:
            self.validate()
        if cfg.keep_best:
            self.agent.actor.load_state_dict(self.best["actor"])
        return self.final_evaluation(
            {
                "selected_frames": self.best["frames"] if cfg.keep_best else self.frames,
                "validation_success_rate": self.best["score"][0],
                "train_frames": self.frames,
                "train_episodes": self.episodes,
                "train_seconds": self.elapsed,
                "train_frames_per_s": self.frames / max(self.elapsed, 1e-9),
            }
        )
