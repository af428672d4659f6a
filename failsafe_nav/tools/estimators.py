"""One trained policy under several localisers on the same seeded episodes: the estimator table.

``python -m failsafe_nav.tools.estimators RUN_DIR [--episodes 200] [--seed 54321] [--arms a b ...]
[--out DIR]`` evaluates the run's best weights under each arm of :data:`ARMS` (localiser overrides,
on top of the run's own config) on the same ``--episodes`` episodes of ``--seed`` and writes
``estimators.json`` and ``estimators.md`` (success, false goal, collision, position and heading
RMSE, NEES mean / median / share inside the 95% bound, with 95% Wilson intervals on the rates).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
import yaml

from failsafe_nav.config import load_config
from failsafe_nav.config.overrides import override_root
from failsafe_nav.evaluation.episodes import evaluate_policy
from failsafe_nav.localisation.uncertainty import CHI2_2DOF_9999
from failsafe_nav.pipeline import make_env
from failsafe_nav.reporting.markdown import pipe_table
from failsafe_nav.training.checkpoint import load_policy

FS1, FS2 = "localiser.proposal=fastslam1", "localiser.proposal=fastslam2"
# every setting spelt out, so that the table does not move when a default does
ARMS = {
    "ground_truth": ["localiser=ground_truth"],
    "dead_reckoning": ["localiser=dead_reckoning", "localiser.motion_noise_scale=1"],
    "pf_fastslam1_P100": ["localiser=particle_filter", FS1, "localiser.motion_noise_scale=1"],
    "pf_fastslam1_P100_noise2x": ["localiser=particle_filter", FS1, "localiser.motion_noise_scale=2"],
    "pf_fastslam1_P1000": [
        "localiser=particle_filter",
        FS1,
        "localiser.motion_noise_scale=1",
        "localiser.num_particles=1000",
    ],
    "pf_fastslam2_P100": ["localiser=particle_filter", FS2, "localiser.motion_noise_scale=1"],
    "pf_fastslam2_P100_noise1.25x": ["localiser=particle_filter", FS2, "localiser.motion_noise_scale=1.25"],
    "pf_fastslam2_P1000": [
        "localiser=particle_filter",
        FS2,
        "localiser.motion_noise_scale=1",
        "localiser.num_particles=1000",
    ],
    # EKF-SLAM as it was before the long-run work (standard Jacobians, nothing added)
    **{
        f"ekf_slam_{association}": [
            "localiser=ekf_slam",
            f"localiser.association={association}",
            "localiser.motion_noise_scale=1",
            "localiser.jacobians=standard",
            "localiser.reanchor_distance=0",
            "localiser.outlier_gate=0",
            "localiser.position_noise_std=0",
        ]
        for association in ("known", "nearest")
    },
    # the OC-EKF alone, at the motion-noise scales tried on the validation episodes
    **{
        f"ekf_slam_oc_{association}_noise{scale}x": [
            "localiser=ekf_slam",
            f"localiser.association={association}",
            f"localiser.motion_noise_scale={scale}",
            "localiser.jacobians=observability_constrained",
            "localiser.reanchor_distance=1.0",
            "localiser.outlier_gate=0",
            "localiser.position_noise_std=0",
        ]
        for association in ("known", "nearest")
        for scale in (1, 1.25, 1.5)
    },
    # `localiser=ekf_slam` as it now is
    **{
        f"ekf_slam_recommended_{association}": [
            "localiser=ekf_slam",
            f"localiser.association={association}",
            "localiser.motion_noise_scale=1",
            "localiser.jacobians=observability_constrained",
            "localiser.reanchor_distance=1.0",
            f"localiser.outlier_gate={CHI2_2DOF_9999}",
            "localiser.position_noise_std=0.01",
        ]
        for association in ("known", "nearest")
    },
}
COLUMNS = (
    "success_rate",
    "false_goal_rate",
    "collision_rate",
    "position_error_rmse",
    "heading_error_rmse",
    "position_nees_mean",
    "position_nees_median",
    "nees_within_95_fraction",
)


def run_overrides(run_dir: Path) -> list[str]:
    """The overrides the training run was started with (its ``.hydra/overrides.yaml``), minus run plumbing."""
    saved = run_dir / ".hydra" / "overrides.yaml"
    if not saved.is_file():
        return []
    return [
        o
        for o in yaml.safe_load(saved.read_text()) or []
        if override_root(o) not in ("hydra", "resume", "checkpoint", "recorder", "train")
    ]


def evaluate_arms(
    run_dir: Path, arms: dict[str, list[str]], episodes: int, seed: int, extra: list[str] = ()
) -> dict[str, dict]:
    """Summary per arm of the run's policy on the same ``episodes`` episodes of ``seed``."""
    base = run_overrides(run_dir)
    policy = load_policy(run_dir)
    results = {}
    for name, overrides in arms.items():
        cfg = load_config([*base, *overrides, *extra])
        env = make_env(cfg, num_envs=episodes, seed=seed, device="cpu")
        start = time.perf_counter()
        summary, _ = evaluate_policy(env, policy, seed, cfg.env.max_steps)
        summary["wall_s"] = time.perf_counter() - start
        summary["overrides"] = [*overrides, *extra]
        results[name] = summary
        env.close()
    return results


def _cell(summary: dict, key: str) -> str:
    value = summary.get(key)
    if value is None:
        return "n/a"
    if key.endswith("_rate"):
        low, high = summary[f"{key}_ci95"]
        return f"{100 * value:.1f} [{100 * low:.0f}, {100 * high:.0f}]"
    if key == "nees_within_95_fraction":
        return f"{100 * value:.1f}"
    return f"{value:.3f}" if "error" in key else f"{value:.2f}"


def markdown(results: dict[str, dict]) -> str:
    headers = [
        "arm",
        "success % [95% CI]",
        "false goal %",
        "collision %",
        "RMSE m",
        "heading RMSE rad",
        "NEES mean",
        "NEES median",
        "NEES <= 5.99 %",
    ]
    return pipe_table(headers, ([name, *(_cell(summary, key) for key in COLUMNS)] for name, summary in results.items()))


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=54321, help="episode seed (54321: the held-out set)")
    parser.add_argument("--arms", nargs="*", default=list(ARMS), help=f"of {', '.join(ARMS)}")
    parser.add_argument("--override", nargs="*", default=[], help="extra overrides for every arm")
    parser.add_argument("--out", type=Path, default=None, help="output dir (default: RUN_DIR/estimators)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    unknown = [a for a in args.arms if a not in ARMS]
    if unknown:
        parser.error(f"unknown arm(s) {', '.join(unknown)}: expected some of {', '.join(ARMS)}")
    torch.set_num_threads(args.threads)
    results = evaluate_arms(args.run_dir, {a: ARMS[a] for a in args.arms}, args.episodes, args.seed, args.override)
    out = args.out or args.run_dir / "estimators"
    out.mkdir(parents=True, exist_ok=True)
    (out / "estimators.json").write_text(json.dumps(results, indent=2))
    table = markdown(results)
    (out / "estimators.md").write_text(table + "\n")
    print(table)
    return results


if __name__ == "__main__":
    main()
