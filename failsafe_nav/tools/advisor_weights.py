"""Where ADVISOR trusts the teacher: a finished ``teacher.weighting=advisor`` run's auxiliary actor
on the states its teacher visits, by clearance.

``python -m failsafe_nav.tools.advisor_weights RUN_DIR [--envs 64] [--steps 400] [--seed 777]``
lets the run's teacher drive ``--envs`` envs of the run's own chain (its map, localiser and reward)
for ``--steps`` steps, and prints, per band of true clearance to the nearest landmark's surface (m),
the share of the visited states, the auxiliary actor's probability p of the teacher's action, ADVISOR's
weight w = p ** alpha, and how often the auxiliary actor's most probable action is the teacher's.
It reads the run's ``config.yaml`` and ``checkpoints/latest.pt`` (which keeps the auxiliary actor).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from omegaconf import OmegaConf

from failsafe_nav.agents.base import env_sizes_of
from failsafe_nav.arguments import ConfigError, build_from
from failsafe_nav.pipeline import run_parts
from failsafe_nav.reporting.markdown import pipe_table
from failsafe_nav.training.checkpoint import LATEST

CLEARANCE_BANDS = ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, float("inf")))  # m


def advisor_weights_by_clearance(run_dir: Path, envs: int = 64, steps: int = 400, seed: int = 777) -> list[dict]:
    """One row per :data:`CLEARANCE_BANDS` band: ``share`` of the states the teacher visits, the mean
    ``p``, ``w`` and ``agreement`` there (see the module docstring)."""
    run_dir = Path(run_dir)
    cfg = OmegaConf.load(run_dir / "config.yaml")
    if cfg.get("teacher") is None or cfg.teacher.get("weighting") != "advisor":
        raise ConfigError(f"{run_dir} was not trained with teacher.weighting=advisor: it has no auxiliary actor")
    state = torch.load(run_dir / "checkpoints" / LATEST, weights_only=False, map_location="cpu")
    env = run_parts(cfg).env(num_envs=envs, seed=seed, device="cpu")
    teacher = build_from(cfg.teacher)
    teacher.policy.bind(env)
    advisor = teacher.make_advisor(*env_sizes_of(env), "cpu")
    saved = state.get("teacher") or state["agent"]  # ADVISOR's actor was the agent's before it had its own entry
    advisor.network.load_state_dict(saved["advisor"]["network"])
    base, visited = env.base_env, []
    torch.manual_seed(seed)
    with torch.no_grad():
        tensordict = env.reset()
        for _ in range(steps):
            tensordict = teacher.policy(tensordict)
            distance = torch.linalg.vector_norm(base.landmarks - base.pose[:, None, :2], dim=-1)
            clearance = distance.masked_fill(~base.landmark_mask, float("inf")).amin(-1) - base.landmark_radius
            logits, action = advisor.network(tensordict.get("observation")), tensordict.get("action").long()
            p = torch.softmax(logits, -1).gather(-1, action[:, None]).squeeze(-1)
            visited.append(torch.stack([clearance, p, (logits.argmax(-1) == action).float()], -1))
            _, tensordict = env.step_and_maybe_reset(tensordict)
    clearance, p, agreement = torch.cat(visited).T
    rows = []
    for low, high in CLEARANCE_BANDS:
        band = (clearance >= low) & (clearance < high)
        if band.any():
            rows.append(
                {
                    "clearance": f"[{low:g}, {high:g}) m",
                    "share": float(band.float().mean()),
                    "p": float(p[band].mean()),
                    "w": float((p[band] ** teacher.advisor_alpha).mean()),
                    "agreement": float(agreement[band].mean()),
                }
            )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--seed", type=int, default=777)
    args = parser.parse_args(argv)
    try:
        rows = advisor_weights_by_clearance(args.run_dir, args.envs, args.steps, args.seed)
    except (ConfigError, FileNotFoundError) as err:
        parser.exit(2, f"advisor_weights: {err}\n")
    header = ["clearance", "share of states (%)", "p(teacher's action)", "ADVISOR's w", "argmax agreement"]
    body = [
        [r["clearance"], f"{100 * r['share']:.1f}", f"{r['p']:.3f}", f"{r['w']:.3f}", f"{r['agreement']:.3f}"]
        for r in rows
    ]
    print(pipe_table(header, body))


if __name__ == "__main__":
    main()
