"""The main job's training speed and where its time goes (``python -m failsafe_nav.bench --only
training``), and its held-out success over seeds (``--held-out-seeds``).

This file needs only ``load_config`` and the ``Trainer``, which every commit since the config house
moved has had: ``bench --against REV`` runs it as a script in a fresh interpreter against an earlier
commit's package (a git worktree on ``PYTHONPATH``), so that the two commits are measured by the same
code, alternately, on the same machine. ``python failsafe_nav/tools/training_rate.py --frames N``
prints one JSON line. So the project's modules are imported inside the functions, not at the top.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from failsafe_nav import load_config
from failsafe_nav.agents.replay import replay_state
from failsafe_nav.training.trainer import Trainer

# the README's first command
MAIN_JOB = ("localiser=ekf_slam", "map=route_mix", "arm=belief_route")
# the committed 5-seed figure on the main job's own held-out episodes (docs/route_choice.md, route
# study, 200 episodes, validation every 100k frames), trained with the defaults before 2026-12-24
COMMITTED_SUCCESS = {"at_its_stop": (50.3, 3.5), "at_most_10_percent_false_goals": (51.8, 3.9)}


def main_job_rate(frames: int, overrides=()) -> dict:
    """Train the main job for ``frames`` (validated halfway and at the end, 200 episodes each, a
    10-episode final evaluation): frames/s and the seconds of the learner (``Agent.learn``: storing,
    sampling, the gradient steps), of validation, and of the rest (the collector: env chain and policy)."""
    cfg = load_config(
        [
            *MAIN_JOB,
            f"train.total_frames={frames}",
            f"train.validation_every_frames={frames // 2}",
            "train.checkpoint_every_frames=0",
            "train.progress_bar=false",
            "logger=none",
            "eval.episodes=10",
            "recorder=none",
            *overrides,
        ]
    )
    seconds = {"learner": 0.0, "validation": 0.0}
    with tempfile.TemporaryDirectory() as folder:
        trainer = Trainer(cfg, folder)
        timed(trainer.agent, "learn", seconds, "learner")
        timed(trainer, "validate", seconds, "validation")
        summary = trainer.train()
    # the loop's seconds; both validations fall inside it (halfway and at its last batch)
    train_s = summary["train_seconds"]
    env_s = train_s - seconds["learner"] - seconds["validation"]
    return {
        "frames": summary["train_frames"],
        "frames_per_s": summary["train_frames_per_s"],
        "train_s": train_s,
        "seconds_for_400k_frames": 400_000 / summary["train_frames_per_s"],
        "share_env": env_s / train_s,
        "share_learner": seconds["learner"] / train_s,
        "share_validation": seconds["validation"] / train_s,
        "learner_ms_per_update": seconds["learner"] * 1e3 / max(trainer.updates * cfg.agent.updates_per_batch, 1),
        "num_envs": cfg.env.num_envs,
        "frames_per_batch": cfg.train.frames_per_batch,
        "updates_per_batch": cfg.agent.updates_per_batch,
        "num_threads": cfg.train.num_threads,
    }


def timed(owner, name: str, seconds: dict, key: str) -> None:
    """Add the wall time of every call of ``owner.name`` to ``seconds[key]``."""
    method = getattr(owner, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            seconds[key] += time.perf_counter() - start

    setattr(owner, name, wrapper)


def held_out_success(seeds, frames: int = 400_000, overrides=()) -> dict:
    """The main job trained for ``frames`` per seed as the committed route study trained it
    (validation every 100k frames) and evaluated on the same 200 held-out episodes: success at its
    stop (``reward.goal_confidence``) and at <= 10% false goals (the rule chosen on validation
    episodes), per seed and as mean and sample standard deviation, beside the committed figure."""
    runs = {}
    for seed in seeds:
        cfg = load_config(
            [
                *MAIN_JOB,
                f"seed={seed}",
                f"train.total_frames={frames}",
                "train.validation_every_frames=100000",
                "train.checkpoint_every_frames=0",
                "train.progress_bar=false",
                "logger=none",
                "eval.episodes=200",
                "recorder=none",
                *overrides,
            ]
        )
        with tempfile.TemporaryDirectory() as folder:
            metrics = Trainer(cfg, folder).train()
        points = {point["false_goal_budget"]: point for point in metrics["stop_rules"]["operating_points"]}
        runs[seed] = {
            "at_its_stop": 100 * metrics["success_rate"],
            "at_most_10_percent_false_goals": 100 * points[0.1]["success_rate"],
            "rule_at_most_10_percent": points[0.1]["rule"],
            "collision": 100 * metrics["collision_rate"],
            "timeout": 100 * metrics["timeout_rate"],
            "frames_per_s": metrics["train_frames_per_s"],
        }
    out: dict = {"seeds": runs}
    for key, committed in COMMITTED_SUCCESS.items():
        values = [run[key] for run in runs.values()]
        spread = statistics.stdev(values) if len(values) > 1 else 0.0
        out[key] = {"mean": statistics.fmean(values), "std": spread, "committed_mean_std": committed}
    return out


def checkpoint_figures(frames: int) -> dict[str, float]:
    """The default config's checkpoint sizes and save time after ``frames`` frames."""
    import torch

    cfg = load_config(
        [
            f"train.total_frames={frames}",
            "agent.init_random_frames=2560",
            "train.validation_every_frames=0",
            "train.checkpoint_every_frames=0",
            "train.validation_episodes=10",
            "train.progress_bar=false",
            "logger=none",
            "eval.episodes=10",
            "recorder=none",
        ]
    )
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, tmp)
        trainer.train()
        folder = Path(tmp) / "checkpoints"
        completed_mb = sum(p.stat().st_size for p in folder.glob("*.pt")) / 1e6  # latest.pt (no buffer) + best.pt
        packed = io.BytesIO()
        torch.save(replay_state(trainer.agent.buffer), packed)  # the buffer as latest.pt holds it while training
        start = time.perf_counter()
        path = trainer.save()  # the full resumable checkpoint, replay buffer included, as while training
        save_s = time.perf_counter() - start
        checkpoint_mb = path.stat().st_size / 1e6
    return {
        "checkpoint_save_s": save_s,
        "checkpoint_mb": checkpoint_mb,
        "checkpoint_bytes_per_buffered_frame": packed.getbuffer().nbytes / len(trainer.agent.buffer),
        "completed_run_checkpoints_mb": completed_mb,
    }


def repository_root() -> Path:
    """The git checkout this package runs from (an editable install), or a one-line error."""
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        raise SystemExit(f"bench --against needs the package in a git checkout; {root} is not one")
    return root


def side_by_side(revision: str, frames: int, rounds: int = 2, overrides=()) -> dict:
    """The main job's rate at ``revision`` (a git worktree) and at this checkout, alternately
    ``rounds`` times each in fresh interpreters, by this checkout's ``training_rate.py``: the
    medians and their ratio, and each round's ratio with their median (a round's two runs are
    minutes apart, so the machine's drift falls on both; the medians may come from different
    rounds)."""
    root = repository_root()
    script = Path(__file__).resolve()
    runs: dict[str, list[dict]] = {revision: [], "this checkout": []}
    with tempfile.TemporaryDirectory() as tmp:
        worktree = Path(tmp) / "previous"
        subprocess.run(
            ["git", "-C", str(root), "worktree", "add", "-q", "--detach", str(worktree), revision], check=True
        )
        try:
            for _ in range(rounds):
                for label, package_root in ((revision, worktree), ("this checkout", root)):
                    env = {**os.environ, "PYTHONPATH": str(package_root)}
                    done = subprocess.run(
                        [sys.executable, str(script), "--frames", str(frames), *overrides],
                        cwd=package_root,
                        env=env,
                        capture_output=True,
                        text=True,
                        check=False,
                    )
                    if done.returncode != 0:
                        raise SystemExit(f"the rate at {label} failed: {done.stderr.strip().splitlines()[-1:]}")
                    runs[label].append(json.loads(done.stdout.strip().splitlines()[-1]))
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(worktree)], check=False)
    medians = {label: statistics.median(r["frames_per_s"] for r in found) for label, found in runs.items()}
    paired = [ours["frames_per_s"] / theirs["frames_per_s"] for theirs, ours in zip(*runs.values())]
    return {
        "runs": runs,
        "median_frames_per_s": medians,
        "speed_up": medians["this checkout"] / medians[revision],
        "speed_up_per_round": paired,
        "median_speed_up_per_round": statistics.median(paired),
    }


def teaching_rate(frames: int) -> dict[str, float]:
    """Frames/s of one DQN run on the route study's training (route_mix, EKF-SLAM) without and with
    ``teacher=coastal_planner`` (same frames and warm-up), and the planner's per-episode plan (ms)."""
    common = [
        "+experiment=route_study",
        "arm=belief_route",
        f"train.total_frames={frames}",
        "agent.init_random_frames=2560",
        "train.validation_every_frames=0",
        "train.checkpoint_every_frames=0",
        "train.validation_episodes=10",
        "logger=none",
        "eval.episodes=2",
        "eval.trace_episodes=0",
        "recorder=none",
    ]
    rates, plan_ms = {}, float("nan")
    for teacher in ("none", "coastal_planner"):
        with tempfile.TemporaryDirectory() as tmp:
            trainer = Trainer(load_config([*common, f"teacher={teacher}"]), tmp)
            rates[teacher] = trainer.train()["train_frames_per_s"]
            if trainer.teacher is not None:
                planner, plans = trainer.teacher.policy, 10
                start = time.perf_counter()
                for _ in range(plans):
                    planner.field_for(0, planner.blind_cost)
                plan_ms = (time.perf_counter() - start) / plans * 1e3
    return {
        "rl_only_frames_per_s": rates["none"],
        "with_teacher_frames_per_s": rates["coastal_planner"],
        "slowdown": rates["none"] / rates["coastal_planner"],
        "coastal_plan_ms": plan_ms,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=102_400)
    parser.add_argument("overrides", nargs="*", help="key=value overrides of the main job")
    args = parser.parse_args(argv)
    print(json.dumps(main_job_rate(args.frames, args.overrides)))


if __name__ == "__main__":
    main()
