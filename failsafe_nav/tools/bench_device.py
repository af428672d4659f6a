"""``python -m failsafe_nav.tools.bench --device cuda``: one command that checks and measures a device.

In one run of a few minutes it

1. **self-checks** the device: each localiser on the device against the same localiser on the
   CPU, fed the same scripted measurements step for step (EKF-SLAM to 1e-4; the particle filter,
   whose random stream differs per device, by its accuracy), then the full chain of each
   measured configuration for a few steps on the device (finite, the right shapes) with its host
   reads per steady-state step counted, and, on CUDA, the synchronisations
   ``torch.cuda.set_sync_debug_mode`` reports from this package's code;
2. **measures**, in the format of Isaac Lab's benchmark tables, env-steps/s of the env alone, with
   the main job's DQN policy choosing the actions, and with training (frames/s of the DQN trainer,
   ``train.frames_per_batch`` = 4 B), for B in 256, 1024, 4096 (and 16384 with ``--large``), for
   ground truth, EKF-SLAM and FastSLAM 2.0 at P = 100, with the peak device memory.

Timing synchronises the device before every clock read. A batch whose estimated state does not fit
the device's free memory is refused before it is built (one line with the estimate). Without the
device: one line naming what is missing, exit status 2. ``--device cpu --smoke`` runs every part
at a toy size (the test suite does).
"""

from __future__ import annotations

import sys
import tempfile
import time
import warnings

import torch

from failsafe_nav.agents.base import make_agent
from failsafe_nav.arguments import ConfigError
from failsafe_nav.config import load_config
from failsafe_nav.localisation import EKFSLAMLocaliser, ParticleFilterLocaliser
from failsafe_nav.pipeline import make_env
from failsafe_nav.testing.scenes import LoopScene, loop_landmarks
from failsafe_nav.tools.host_reads import chain_host_reads
from failsafe_nav.training.memory import GB, available_bytes, estimate
from failsafe_nav.training.trainer import Trainer

CHAINS = {
    "ground_truth": ["localiser=ground_truth"],
    "ekf_slam": ["localiser=ekf_slam"],
    "fastslam2_P100": ["localiser=particle_filter", "localiser.proposal=fastslam2", "localiser.num_particles=100"],
}
HOST_READ_BOUND = {"ground_truth": 0, "ekf_slam": 1, "fastslam2_P100": 1}  # per steady-state step
BATCHES = (256, 1024, 4096)
LARGE_BATCH = 16384
SMOKE_BATCHES = (8,)


class DeviceCheckFailed(RuntimeError):
    """A self-check found the device's results differ from the CPU's."""


def resolve_device(name: str) -> torch.device:
    """The device named, or SystemExit(2) with one line saying what is missing."""
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        print(
            f"--device {name}: no CUDA device is visible to torch {torch.__version__} "
            f"(torch.cuda.is_available() is False; CUDA build: {torch.version.cuda or 'none'})",
            file=sys.stderr,
        )
        raise SystemExit(2)
    if device.type not in ("cpu", "cuda"):
        print(f"--device {name}: only cpu and cuda are supported", file=sys.stderr)
        raise SystemExit(2)
    return device


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def free_bytes(device: torch.device) -> float | None:
    if device.type == "cuda":
        return float(torch.cuda.mem_get_info(device)[0])
    return available_bytes()


def check_fits(cfg, batch: int, device: torch.device, free: float | None = None) -> float:
    """The estimated bytes of ``batch`` envs of ``cfg`` (their localiser's state and working copies);
    raises ConfigError in one line when that exceeds the device's ``free`` memory (asked of the
    device when not given)."""
    sized = cfg.copy()
    sized.env.num_envs = batch
    sized.train.validation_episodes = 0
    sized.eval.episodes = 0
    need = sum(part.bytes for part in estimate(sized) if part.what != "replay buffer")
    free = free_bytes(device) if free is None else free
    if free is not None and need > free:
        raise ConfigError(
            f"B={batch} with localiser={cfg.localiser._target_.rsplit('.', 1)[-1]} needs about {need / GB:.1f} GB "
            f"of {device} memory, more than the {free / GB:.1f} GB free: use a smaller batch"
        )
    return need


def config(overrides, device: torch.device):
    return load_config([*overrides, f"device={device.type}", "logger=none", "recorder=none"])


def self_check(device: torch.device, smoke: bool) -> dict:
    """Localisers on the device against the CPU, step for step; the chains on the device."""
    from tensordict import TensorDict

    steps, particles = (10, 20) if smoke else (200, 100)
    results: dict = {}
    for name, make in (
        ("ekf_slam", lambda: EKFSLAMLocaliser()),
        (
            "fastslam2_P100",
            lambda: ParticleFilterLocaliser(num_particles=particles, proposal="fastslam2", sync_free=True),
        ),
    ):
        scene = LoopScene(16, loop_landmarks(), seed=1)
        cpu, here = make(), make().to(device)
        empty = TensorDict({"landmark_range": torch.zeros(16, 8)}, [16])
        cpu.start(torch.arange(16), scene.pose.clone(), empty)
        here.start(torch.arange(16, device=device), scene.pose.to(device), empty.to(device))
        gap, errors = 0.0, {"cpu": 0.0, "device": 0.0}
        for _ in range(steps):
            measured = scene.step()
            cpu.update(measured)
            here.update(measured.to(device))
            a, b = cpu.outputs(None)["pose_estimate"], here.outputs(None)["pose_estimate"].cpu()
            gap = max(gap, float((a - b).abs().max()))
            errors["cpu"] += float((a[:, :2] - scene.pose[:, :2]).norm(dim=-1).mean()) / steps
            errors["device"] += float((b[:, :2] - scene.pose[:, :2]).norm(dim=-1).mean()) / steps
        if name == "ekf_slam" and gap > 1e-4:
            raise DeviceCheckFailed(f"EKF-SLAM on {device} departs from the CPU by {gap:.2e} m/rad (allowed 1e-4)")
        if errors["device"] > 2 * errors["cpu"] + 0.02:
            raise DeviceCheckFailed(
                f"{name} on {device}: mean error {errors['device']:.3f} m against {errors['cpu']:.3f} m on the CPU"
            )
        results[name] = {"max_estimate_gap_vs_cpu": gap, "mean_error_m": errors}
    for name, overrides in CHAINS.items():
        cfg = config(
            [*overrides, "localiser.num_particles=20"] if smoke and "particle" in overrides[0] else overrides, device
        )
        if "particle" in overrides[0]:
            cfg.localiser.sync_free = True
        env = make_env(cfg, num_envs=8 if smoke else 32)
        td = env.rollout(5 if smoke else 10, break_when_any_done=False)
        if td.device.type != device.type or not bool(torch.isfinite(td["next", "observation"]).all()):
            raise DeviceCheckFailed(f"the {name} chain on {device} produced non-finite observations")
        reads = chain_host_reads(cfg, batch=8 if smoke else 32, steps=3 if smoke else 5).from_package("failsafe_nav")
        results[f"{name}_host_reads_per_step"] = reads
        if reads > HOST_READ_BOUND[name]:
            raise DeviceCheckFailed(
                f"the {name} chain reads the host {reads:g} times per step (bound {HOST_READ_BOUND[name]})"
            )
        if device.type == "cuda":
            results[f"{name}_cuda_syncs_per_step"] = cuda_syncs_per_step(env, steps=5)
    return results


def cuda_syncs_per_step(env, steps: int) -> float:
    """Synchronisations per steady-state step that ``torch.cuda.set_sync_debug_mode`` warns of
    from this package's code (the cross-check of the host-read counter)."""
    from torchrl.envs.utils import step_mdp

    td = step_mdp(env.rand_step(env.reset()))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        torch.cuda.set_sync_debug_mode("warn")
        try:
            for _ in range(steps):
                td = step_mdp(env.rand_step(td))
        finally:
            torch.cuda.set_sync_debug_mode("default")
    return sum("failsafe_nav" in str(w.filename) for w in caught) / steps


def _rate(step, batch: int, steps: int, device: torch.device) -> float:
    step()  # warm-up (lazy allocations, first-step paths)
    synchronize(device)
    start = time.perf_counter()
    for _ in range(steps):
        step()
    synchronize(device)
    return steps * batch / (time.perf_counter() - start)


def env_rates(cfg, batch: int, steps: int, device: torch.device) -> dict[str, float]:
    """Env-steps/s of the chain alone (random actions) and with the agent's exploring policy choosing
    them, with automatic partial resets as a collector steps."""
    env = make_env(cfg, num_envs=batch)
    agent = make_agent(cfg.agent, env, device)
    state = {"td": env.reset()}

    def random_step():
        _, state["td"] = env.step_and_maybe_reset(env.rand_action(state["td"]))

    def policy_step():
        with torch.no_grad():
            _, state["td"] = env.step_and_maybe_reset(agent.policy(state["td"]))

    rates = {"env": _rate(random_step, batch, steps, device), "policy": _rate(policy_step, batch, steps, device)}
    env.close()
    return rates


def training_rate(overrides, batch: int, device: torch.device, batches: int, smoke: bool = False) -> float:
    """Frames/s of the (DQN) trainer with ``batch`` envs and 4 B frames per batch, after one batch
    of random frames (its final evaluation is kept to 2 episodes, of 50 steps at most in a smoke run)."""
    frames = 4 * batch
    cfg = config(
        [
            *overrides,
            f"env.num_envs={batch}",
            f"train.frames_per_batch={frames}",
            f"train.total_frames={frames * (batches + 1)}",
            f"agent.init_random_frames={frames}",
            f"agent.buffer_size={max(frames * (batches + 1), 1024)}",
            f"agent.batch_size={min(256, frames)}",
            "train.validation_every_frames=0",
            "train.checkpoint_every_frames=0",
            "train.progress_bar=false",
            "train.validation_episodes=2",
            "eval.episodes=2",
            *(["env.max_steps=50"] if smoke else []),
        ],
        device,
    )
    with tempfile.TemporaryDirectory() as tmp:
        summary = Trainer(cfg, tmp).train()
    return float(summary["train_frames_per_s"])


def measure(device: torch.device, batches, smoke: bool) -> list[dict]:
    rows = []
    steps = 5 if smoke else 50
    for name, overrides in CHAINS.items():
        if smoke and "particle" in overrides[0]:
            overrides = [*overrides, "localiser.num_particles=20"]
        for batch in batches:
            cfg = config([*overrides, f"env.num_envs={batch}"], device)
            estimated = check_fits(cfg, batch, device)
            if device.type == "cuda":
                torch.cuda.empty_cache()
                torch.cuda.reset_peak_memory_stats(device)
            rates = env_rates(cfg, batch, steps, device)
            rates["training"] = training_rate(overrides, batch, device, batches=1 if smoke else 3, smoke=smoke)
            peak = torch.cuda.max_memory_allocated(device) / 1e6 if device.type == "cuda" else None
            rows.append({"chain": name, "B": batch, **rates, "peak_mb": peak, "estimated_mb": estimated / 1e6})
    return rows


def table(rows: list[dict], device: torch.device) -> str:
    """Markdown in the layout of Isaac Lab's benchmark tables: one row per chain and batch."""
    lines = [
        f"| chain | # envs | env steps/s | + policy inference steps/s | + training frames/s | peak {device.type} MB |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        peak = f"{r['peak_mb']:.0f}" if r["peak_mb"] is not None else f"n/a (est. {r['estimated_mb']:.0f})"
        lines.append(
            f"| {r['chain']} | {r['B']} | {r['env']:,.0f} | {r['policy']:,.0f} | {r['training']:,.0f} | {peak} |"
        )
    return "\n".join(lines)


def run(device_name: str, large: bool = False, smoke: bool = False, batches=None) -> dict:
    """The self-check, then the table; returns both (the table also printed)."""
    device = resolve_device(device_name)
    torch.manual_seed(0)
    header = {"device": str(device), "torch": torch.__version__}
    if device.type == "cuda":
        header["device_name"] = torch.cuda.get_device_name(device)
    try:
        checks = self_check(device, smoke)
    except DeviceCheckFailed as err:
        print(f"self-check failed: {err}", file=sys.stderr)
        raise SystemExit(1) from None
    chosen = batches or (SMOKE_BATCHES if smoke else (*BATCHES, LARGE_BATCH) if large else BATCHES)
    rows = measure(device, chosen, smoke)
    text = table(rows, device)
    print(f"{header}\nself-check passed: {checks}\n\n{text}")
    return {**header, "self_check": checks, "rows": rows, "table": text}
