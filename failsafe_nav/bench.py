"""``python -m failsafe_nav.bench``: throughput figures as JSON.

Each figure is measured next to a reference in the same run, so it also reads as a ratio:
the simulator and chain against a per-env NumPy loop doing the same step (kinematics, sensor,
binning), training against the bare cost of its gradient updates.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time

import numpy as np
import torch

from failsafe_nav.config import load_config
from failsafe_nav.pipeline import make_base_env, make_env


def _rate(fn, steps: int, batch: int, repeats: int = 3) -> float:
    """Best env-steps/s over ``repeats`` runs of ``steps`` calls of ``fn`` on ``batch`` envs."""
    fn()  # warm-up
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            fn()
        best = max(best, steps * batch / (time.perf_counter() - start))
    return best


def chain_rate(cfg, batch: int, steps: int, bare: bool = False) -> float:
    """Env-steps/s with random actions and automatic partial resets (as a collector steps)."""
    env = make_base_env(cfg, num_envs=batch, seed=0) if bare else make_env(cfg, num_envs=batch, seed=0)
    gen = torch.Generator().manual_seed(0)
    state = {"td": env.reset()}
    actions = env.action_spec_unbatched.n

    def step():
        td = state["td"].set("action", torch.randint(0, actions, (batch,), generator=gen))
        _, state["td"] = env.step_and_maybe_reset(td)

    return _rate(step, steps, batch)


def reference_step_rate(batch: int, steps: int, landmarks: int = 40, n_bins: int = 36) -> float:
    """A straightforward per-env NumPy loop: unicycle step, range-bearing scan, binning."""
    rng = np.random.default_rng(0)
    poses = rng.uniform(0, 30, (batch, 3))
    maps = rng.uniform(0, 30, (batch, landmarks, 2))
    width = 2 * math.pi / n_bins

    def step():
        for i in range(batch):
            x, y, th = poses[i]
            w = rng.choice([-2.0, -1.0, 0.0, 1.0, 2.0]) + rng.normal(0, 0.05)
            v = 1.0 + rng.normal(0, 0.05)
            th_mid = th + 0.5 * w * 0.25
            x += v * 0.25 * math.cos(th_mid)
            y += v * 0.25 * math.sin(th_mid)
            th = (th + w * 0.25 + math.pi) % (2 * math.pi) - math.pi
            poses[i] = (x, y, th)
            nearest = np.full(n_bins, 5.0)
            counts = np.zeros(n_bins)
            for lx, ly in maps[i]:
                r = math.hypot(lx - x, ly - y)
                if r <= 5.0:
                    b = (math.atan2(ly - y, lx - x) - th + math.pi) % (2 * math.pi)
                    k = min(int(b / width), n_bins - 1)
                    nearest[k] = min(nearest[k], r)
                    counts[k] += 1

    return _rate(step, steps, batch, repeats=2)


def training_rate(frames: int) -> dict[str, float]:
    """Frames/s of the default training config after the random warm-up, and its update cost."""
    from failsafe_nav.training.trainer import Trainer

    cfg = load_config([
        f"train.total_frames={frames}", "train.init_random_frames=2560", "train.eval_every_frames=0",
        "train.checkpoint_every_frames=0", "train.eval_episodes=10", "train.progress_bar=false", "logger=none",
    ])
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, tmp)
        start = time.perf_counter()
        summary = trainer.train()
        total = time.perf_counter() - start
        batch = trainer.buffer.sample()
        updates = 30
        start = time.perf_counter()
        for _ in range(updates):
            trainer.agent.update(batch)
        update_ms = (time.perf_counter() - start) / updates * 1e3
    return {
        "frames_per_s": summary["train_frames_per_s"],
        "wall_s_incl_final_eval": total,
        "update_ms": update_ms,
        "updates_per_batch": cfg.train.updates_per_batch,
        "frames_per_batch": cfg.train.frames_per_batch,
        "num_envs": cfg.env.num_envs,
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run, noisier figures)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest for these sizes here)")
    parser.add_argument("--skip-training", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = load_config()
    steps = 20 if args.quick else 100
    figures: dict = {"torch_threads": args.threads, "device": "cpu", "torch": torch.__version__}
    reference = reference_step_rate(64, max(2, steps // 10))
    figures["reference_numpy_loop_steps_per_s_B64"] = reference
    for batch in (1, 64, 1024):
        chain = chain_rate(cfg, batch, steps)
        bare = chain_rate(cfg, batch, steps, bare=True)
        figures[f"chain_ground_truth_steps_per_s_B{batch}"] = chain
        figures[f"bare_sim_steps_per_s_B{batch}"] = bare
        figures[f"chain_ground_truth_vs_reference_B{batch}"] = chain / reference
    if not args.skip_training:
        figures["training"] = training_rate(20_480 if args.quick else 102_400)
    print(json.dumps(figures, indent=2))
    return figures


if __name__ == "__main__":
    main()
