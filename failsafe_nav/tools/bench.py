"""``python -m failsafe_nav.tools.bench``: throughput figures as JSON.

Each figure is measured next to a reference in the same run, so it also reads as a ratio:
the simulator and chain against a per-env NumPy loop doing the same step (kinematics, sensor,
binning), training against the bare cost of its gradient updates.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from unittest import mock

import numpy as np
import torch

from failsafe_nav.config import load_config
from failsafe_nav.localisation import ParticleFilterLocaliser
from failsafe_nav.pipeline import make_base_env, make_env
from failsafe_nav.testing.reference import ReferenceFastSLAM
from failsafe_nav.testing.scenes import loop_accuracy
from failsafe_nav.tools.bench_device import run as run_on_device
from failsafe_nav.tools.host_reads import chain_host_reads
from failsafe_nav.tools.planner_rates import follower_figures
from failsafe_nav.tools.training_rate import (
    checkpoint_figures,
    held_out_success,
    main_job_rate,
    side_by_side,
    teaching_rate,
)
from failsafe_nav.transforms import action_mask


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


def chain_over_bare(cfg, batch: int, steps: int, resets: bool, rounds: int = 5) -> dict[str, float]:
    """The env chain's and the bare simulator's env-steps/s, measured in alternating rounds of
    ``steps`` steps (so a load that comes and goes hits both alike), best round of each.

    ``resets``: ``step_and_maybe_reset`` with random actions, as a collector steps (about 5% of
    envs reset every step); else ``env.step`` and ``step_mdp`` only, envs that ended stepping on
    (the steady state without resets that issue 19's ratio target names)."""

    def stepper(env):
        gen = torch.Generator().manual_seed(0)
        state = {"td": env.reset()}
        actions = env.action_spec_unbatched.n

        def step():
            td = state["td"].set("action", torch.randint(0, actions, (batch,), generator=gen))
            if resets:
                _, state["td"] = env.step_and_maybe_reset(td)
            else:
                state["td"] = env._step_mdp(env.step(td))  # the step_mdp that step_and_maybe_reset uses

        step()  # warm-up
        return step

    chain = stepper(make_env(cfg, num_envs=batch, seed=0))
    bare = stepper(make_base_env(cfg, num_envs=batch, seed=0))
    best = {"chain": 0.0, "bare": 0.0}
    for _ in range(rounds):
        for name, step in (("chain", chain), ("bare", bare)):
            start = time.perf_counter()
            for _ in range(steps):
                step()
            best[name] = max(best[name], steps * batch / (time.perf_counter() - start))
    return {"chain_steps_per_s": best["chain"], "bare_steps_per_s": best["bare"], "ratio": best["chain"] / best["bare"]}


def chain_ratio_figures(quick: bool) -> dict:
    """Issue 19's ratios: the ground-truth chain over the bare simulator at B = 256 and 1024, with
    and without resets, and every localiser's chain over the bare simulator at B = 256 with resets."""
    steps = 10 if quick else 30
    figures = {}
    for batch in (256, 1024):
        for resets in (False, True):
            key = f"ground_truth_B{batch}_{'with' if resets else 'without'}_resets"
            figures[key] = chain_over_bare(load_config(), batch, steps, resets)
    for name, overrides in LOCALISER_CHAINS.items():
        if name != "ground_truth":
            figures[f"{name}_B256_with_resets"] = chain_over_bare(load_config(overrides), 256, steps, True, rounds=3)
    return figures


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


def _scan(batch: int, slots: int, visible_per_env: int, gen: torch.Generator):
    ranges = 1.0 + 3.5 * torch.rand(batch, slots, generator=gen)
    bearing = (2 * torch.rand(batch, slots, generator=gen) - 1) * math.pi
    visible = torch.zeros(batch, slots, dtype=torch.bool)
    visible[:, :visible_per_env] = True
    return ranges, bearing, visible


def particle_update_figures(
    batch: int, particles: int, steps: int, slots: int = 40, visible_per_env: int = 5, compile: bool = False
) -> dict:
    """Microseconds per particle-observation of the vectorised filter step (motion, EKF updates,
    weights; resampling off, as in the reference figure) on synthetic scans with
    ``visible_per_env`` landmarks in view."""
    from tensordict import TensorDict

    gen = torch.Generator().manual_seed(0)
    pf = ParticleFilterLocaliser(num_particles=particles, resample_threshold=0.0, compile=compile, proposal="fastslam1")
    start = torch.zeros(batch, 3)
    pf.start(torch.arange(batch), start, TensorDict({"landmark_range": torch.zeros(batch, slots)}, [batch]))
    odometry = torch.tensor([[1.0, 0.0]]).expand(batch, 2)
    scans = [_scan(batch, slots, visible_per_env, gen) for _ in range(4)]
    noise = torch.randn(batch, particles, 2, generator=gen)
    uniforms = torch.rand(batch, particles, generator=gen)
    counter = {"i": 0}

    def step():
        ranges, bearing, visible = scans[counter["i"] % 4]
        counter["i"] += 1
        pf.step(odometry, ranges, bearing, visible, noise, uniforms)

    steps_per_s = _rate(step, steps, 1)
    return {
        "us_per_particle_observation": 1e6 / (steps_per_s * batch * particles * visible_per_env),
        "filter_steps_per_s": steps_per_s,
    }


def reference_particle_update_us(particles: int, steps: int, slots: int = 40, visible_per_env: int = 5) -> float:
    """The same figure for the per-particle NumPy reference, one env."""
    gen = torch.Generator().manual_seed(0)
    ref = ReferenceFastSLAM(
        np.zeros(3), particles, 0.25, 0.05, 0.05, 0.05, 0.02, resample_threshold=0.0, max_landmarks=slots
    )
    scans = [tuple(t[0].double().numpy() for t in _scan(1, slots, visible_per_env, gen)) for _ in range(4)]
    noise = np.random.default_rng(0).standard_normal((particles, 2))
    uniforms = np.random.default_rng(1).random(particles)
    counter = {"i": 0}

    def step():
        ranges, bearing, visible = scans[counter["i"] % 4]
        counter["i"] += 1
        ref.step(np.array([1.0, 0.0]), ranges, bearing, visible.astype(bool), noise, uniforms)

    steps_per_s = _rate(step, steps, 1, repeats=2)
    return 1e6 / (steps_per_s * particles * visible_per_env)


def particle_filter_figures(quick: bool) -> dict:
    steps = 5 if quick else 20
    figures: dict = {"reference_us_per_particle_observation_P100": reference_particle_update_us(100, 3 if quick else 6)}
    for batch in (1, 64, 256):
        for particles in (100, 1000):
            update = particle_update_figures(batch, particles, steps if particles == 100 else max(2, steps // 4))
            chain = chain_rate(
                load_config(
                    [
                        "localiser=particle_filter",
                        "localiser.proposal=fastslam1",
                        f"localiser.num_particles={particles}",
                    ]
                ),
                batch,
                steps if particles == 100 else max(2, steps // 4),
            )
            key = f"B{batch}_P{particles}"
            figures[f"us_per_particle_observation_{key}"] = update["us_per_particle_observation"]
            figures[f"speedup_vs_reference_{key}"] = (
                figures["reference_us_per_particle_observation_P100"] / update["us_per_particle_observation"]
            )
            figures[f"chain_particle_filter_steps_per_s_{key}"] = chain
    compiled = particle_update_figures(256, 100, steps, compile=True)  # the first (compiling) call is the warm-up
    figures["us_per_particle_observation_B256_P100_compiled"] = compiled["us_per_particle_observation"]
    figures["speedup_vs_reference_B256_P100_compiled"] = (
        figures["reference_us_per_particle_observation_P100"] / compiled["us_per_particle_observation"]
    )
    figures["chain_particle_filter_steps_per_s_B256_P100_compiled"] = chain_rate(
        load_config(["localiser=particle_filter", "localiser.proposal=fastslam1", "localiser.compile=true"]), 256, steps
    )
    return figures


LOCALISER_CHAINS = {
    "ground_truth": ["localiser=ground_truth"],
    "dead_reckoning": ["localiser=dead_reckoning"],
    "particle_filter_fastslam1_P100": ["localiser=particle_filter", "localiser.proposal=fastslam1"],
    "particle_filter_fastslam2_P100": ["localiser=particle_filter", "localiser.proposal=fastslam2"],
    "ekf_slam_known": ["localiser=ekf_slam"],
    # EKF-SLAM as it was before OC-EKF, its gates, bias state and position noise: the speed reference
    "ekf_slam_standard_known": [
        "localiser=ekf_slam",
        "localiser.jacobians=standard",
        "localiser.reanchor_distance=0",
        "localiser.outlier_gate=0",
        "localiser.position_noise_std=0",
    ],
    "ekf_slam_nearest": ["localiser=ekf_slam", "localiser.association=nearest"],
}


def localiser_figures(quick: bool, batches=(32, 256), thread_counts=(1, 2)) -> dict:
    """Env-steps/s and ms per step of each localiser's full chain beside the ground-truth chain,
    at each batch size and torch thread count (the caller's thread setting is restored)."""
    steps = 10 if quick else 40
    figures: dict = {}
    before = torch.get_num_threads()
    try:
        for threads in thread_counts:
            torch.set_num_threads(threads)
            for name, overrides in LOCALISER_CHAINS.items():
                for batch in batches:
                    rate = chain_rate(load_config(overrides), batch, steps)
                    figures[f"{name}_steps_per_s_B{batch}_threads{threads}"] = rate
                    figures[f"{name}_ms_per_step_B{batch}_threads{threads}"] = 1e3 * batch / rate
    finally:
        torch.set_num_threads(before)
    return figures


def host_read_figures() -> dict:
    """Host reads per steady-state chain step from this package's code, and from TorchRL's, for
    every localiser chain (64 envs, 20 steps, the GPU code paths: see :mod:`failsafe_nav.tools.host_reads`)."""
    figures = {}
    for name, overrides in LOCALISER_CHAINS.items():
        if "particle_filter" in name:
            overrides = [*overrides, "localiser.sync_free=true"]
        counts = chain_host_reads(load_config(overrides))
        figures[name] = {"failsafe_nav": counts.from_package("failsafe_nav"), "torchrl": counts.from_package("torchrl")}
    return figures


GROUPS = ("startup", "env", "particle_filter", "localisers", "host_reads", "accuracy", "follower", "training")
GROUPS += ("teacher",)
STARTUP_COMMANDS = {
    "help": ["--help"],
    "config_error": ["env.num_envs=-1"],  # refused in one line, exit 2
    "composition_error": ["env.num_envs=abc"],
}


def startup_figures(repeats: int = 3) -> dict[str, float]:
    """Wall seconds (best of ``repeats``) of ``python -m failsafe_nav.train`` answering ``--help`` and two
    one-line config errors, with the schema cache warm; and ``--help`` once with it cold (an empty
    cache dir: the first start-up after the sources changed)."""

    def seconds(args: list[str], cache: str) -> float:
        environment = {**os.environ, "XDG_CACHE_HOME": cache}
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "failsafe_nav.train", *args], env=environment, capture_output=True)
        return time.perf_counter() - start

    figures = {}
    with tempfile.TemporaryDirectory() as cold, tempfile.TemporaryDirectory() as warm:
        figures["help_cold_cache_s"] = seconds(["--help"], cold)
        seconds(["--help"], warm)  # fills the cache
        for name, args in STARTUP_COMMANDS.items():
            figures[f"{name}_s"] = min(seconds(args, warm) for _ in range(repeats))
    return figures


def action_mask_figures(quick: bool, batch: int = 128) -> dict:
    """The safety mask's step (``safe_actions``) on the main job's scans (``map=route_mix``, 50
    landmark slots, random driving), in ms: cut to the landmarks in view (``in_view``, as it runs)
    against every slot of the scan (as before the cut), with the share of slots in view."""
    env = make_base_env(load_config(["map=route_mix"]), num_envs=batch, seed=0)
    gen = torch.Generator().manual_seed(0)
    td, scans, actions = env.reset(), [], env.action_spec_unbatched.n
    for _ in range(20):  # collector-like steps: the envs that end reset
        _, td = env.step_and_maybe_reset(td.set("action", torch.randint(0, actions, (batch,), generator=gen)))
        scans.append(tuple(td[key].clone() for key in ("landmark_range", "landmark_bearing", "landmark_visible")))
    loops = action_mask.escape_loops(env.action_table, env.dt)
    clearance = env.landmark_radius + env.robot_radius + 0.25
    repeats = 5 if quick else 50

    def ms_per_step() -> float:
        best = math.inf
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(repeats):
                for ranges, bearings, visible in scans:
                    action_mask.safe_actions(ranges, bearings, visible, loops, clearance)
            best = min(best, (time.perf_counter() - start) / (repeats * len(scans)))
        return 1e3 * best

    in_view = ms_per_step()
    with mock.patch.object(action_mask, "in_view", lambda *scan: scan):
        whole = ms_per_step()
    visible = torch.stack([scan[2] for scan in scans]).float()
    return {
        f"in_view_ms_B{batch}": in_view,
        f"every_slot_ms_B{batch}": whole,
        "speed_up": whole / in_view,
        "slots_in_view_mean": float(visible.sum(-1).mean()),
        "slots": visible.shape[-1],
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run, noisier figures)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest for these sizes here)")
    parser.add_argument("--skip-training", action="store_true")
    parser.add_argument(
        "--against", metavar="REV", help="training: the main job's rate at git revision REV beside this checkout's"
    )
    parser.add_argument(
        "--held-out-seeds",
        type=lambda text: [int(seed) for seed in text.split(",")],
        metavar="0,1,2",
        help="training: also train the main job 400k frames per seed and print its held-out success (long)",
    )
    parser.add_argument(
        "--only",
        choices=GROUPS,
        help="one group of figures",
    )
    parser.add_argument(
        "--device", default=None, help="cuda (or cpu): the device command: self-check and throughput table on it"
    )
    parser.add_argument("--large", action="store_true", help="with --device: also B=16384")
    parser.add_argument("--smoke", action="store_true", help="with --device: toy sizes (the test suite's run)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.device is not None:
        return run_on_device(args.device, large=args.large, smoke=args.smoke)
    cfg = load_config()
    steps = 20 if args.quick else 100
    figures: dict = {"torch_threads": args.threads, "device": "cpu", "torch": torch.__version__}
    figures["cpu"] = platform.processor() or platform.machine()
    if args.only in (None, "startup"):
        figures["startup"] = startup_figures(1 if args.quick else 3)
    if args.only in (None, "env"):
        reference = reference_step_rate(64, max(2, steps // 10))
        figures["reference_numpy_loop_steps_per_s_B64"] = reference
        for batch in (1, 64, 1024):
            chain = chain_rate(cfg, batch, steps)
            bare = chain_rate(cfg, batch, steps, bare=True)
            figures[f"chain_ground_truth_steps_per_s_B{batch}"] = chain
            figures[f"bare_sim_steps_per_s_B{batch}"] = bare
            figures[f"chain_ground_truth_vs_reference_B{batch}"] = chain / reference
        figures["chain_over_bare"] = chain_ratio_figures(args.quick)
        figures["action_mask"] = action_mask_figures(args.quick)
    if args.only in (None, "particle_filter"):
        figures["particle_filter"] = particle_filter_figures(args.quick)
    if args.only in (None, "localisers"):
        figures["localisers"] = localiser_figures(args.quick)
    if args.only in (None, "host_reads"):
        figures["host_reads_per_step"] = host_read_figures()
    if args.only in (None, "accuracy"):
        errors = loop_accuracy(batch=32, steps=500, num_particles=100, seed=1)
        figures["scripted_loop_500_steps_32_robots"] = {
            "particle_filter_mean_error_m": errors.particle_filter,
            "particle_filter_max_error_m": errors.particle_filter_max,
            "dead_reckoning_mean_error_m": errors.dead_reckoning,
            "dead_reckoning_over_particle_filter": errors.dead_reckoning / errors.particle_filter,
            "ekf_slam_mean_error_m": errors.ekf_slam,
            "fastslam2_default_mean_error_m": errors.fastslam2,
        }
    if args.only in (None, "follower"):
        figures["follower"] = follower_figures(10 if args.quick else 50)
    if args.only in (None, "training") and not args.skip_training:
        frames = 20_480 if args.quick else 102_400
        if args.against:
            figures["training_side_by_side"] = side_by_side(args.against, frames)
        else:
            figures["training"] = main_job_rate(frames)
            figures["checkpoints"] = checkpoint_figures(frames // 5)
        if args.held_out_seeds:
            figures["held_out_success"] = held_out_success(args.held_out_seeds)
    if args.only in (None, "teacher") and not args.skip_training:
        figures["teacher"] = teaching_rate(20_480 if args.quick else 102_400)
    print(json.dumps(figures, indent=2))
    return figures


def console_main() -> int:
    """``failsafe-nav-bench``: :func:`main` with exit status 0 (the figures are printed); the
    device command exits 1 when its self-check fails and 2 without the device."""
    main()
    return 0


if __name__ == "__main__":
    main()
