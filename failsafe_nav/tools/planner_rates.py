"""Planner figures for ``python -m failsafe_nav.tools.bench --only follower``: the coastal planner's
follower per call (per-cell and bilinear cost-to-go) and the seen-map planner per step."""

from __future__ import annotations

import time

from hydra.utils import instantiate
from torchrl.envs.utils import step_mdp

from failsafe_nav.config import load_config
from failsafe_nav.pipeline import make_env


def follower_figures(calls: int, batch: int = 256) -> dict[str, float]:
    """ms per call of the coastal planner's follower (5 x 5 rollouts of 4 steps per env, ``batch``
    envs of ``map=strait``, plans made beforehand), its cost-to-go read per cell and bilinearly
    (``agent.smooth_field``), and the seen-map planner per step with its replans (:func:`seen_map_step_ms`)."""
    figures = {}
    for smooth in (False, True):
        cfg = load_config(["agent=coastal_planner", "map=strait", f"agent.smooth_field={str(smooth).lower()}"])
        env = make_env(cfg, num_envs=batch, seed=1, device="cpu")
        planner = instantiate(cfg.agent)
        planner.bind(env)
        state = env.reset()
        planner(state.clone())  # plans every env's episode: not the per-step cost
        start = time.perf_counter()
        for _ in range(calls):
            planner(state.clone())
        figures[f"{'bilinear' if smooth else 'per_cell'}_ms_per_call_B{batch}"] = (
            (time.perf_counter() - start) / calls * 1e3
        )
    figures[f"seen_map_ms_per_step_B{batch}"] = seen_map_step_ms(calls, batch)
    return figures


def seen_map_step_ms(steps: int, batch: int) -> float:
    """ms per call of the seen-map planner over the first ``steps`` steps of ``batch`` EKF-SLAM
    episodes of ``map=strait``, its replans included (it replans as its map grows and every 10
    steps; the env's own step is not timed)."""
    cfg = load_config(["agent=seen_map_planner", "localiser=ekf_slam", "map=strait"])
    env = make_env(cfg, num_envs=batch, seed=1, device="cpu")
    planner = instantiate(cfg.agent)
    td = env.reset()
    planner.bind(env)
    spent = 0.0
    for _ in range(steps):
        start = time.perf_counter()
        td = planner(td)
        spent += time.perf_counter() - start
        td = step_mdp(env.step(td))
    return spent / steps * 1e3
