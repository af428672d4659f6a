"""Long runs with few landmarks: every estimator on the same scripted loops, in every world.

``python -m failsafe_nav.tools.long_runs [--seed 0] [--batch 32] [--steps 400] [--out DIR]``
drives ``--batch`` robots round a 5 m loop for ``--steps`` steps of 0.25 s (100 s by default)
among one of :data:`LAYOUTS`, at each of :data:`NOISES` (the simulator's odometry noise, told to
the filters) and in each of :data:`WORLDS` (the ``world`` config group's departures from the
filters' model), and writes ``long_runs.json`` and ``long_runs.md``: the share of steps inside the
NEES 95% bound over the whole run and in each half, mean NEES, position RMSE, and for the SLAM
filters the map (landmarks seen three times, mapped, duplicates, mean landmark error). Seed 1 is
the validation seed the defaults were chosen on; report another.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import torch
from tensordict import TensorDict

from failsafe_nav.localisation import DeadReckoningLocaliser, EKFSLAMLocaliser, ParticleFilterLocaliser
from failsafe_nav.localisation.map_quality import map_quality
from failsafe_nav.localisation.uncertainty import CHI2_2DOF_95, CHI2_2DOF_9999, position_nees
from failsafe_nav.reporting.markdown import pipe_table
from failsafe_nav.testing.scenes import LongLoopScene, ring

LOOP_RADIUS = 5.0  # m


def ring_layout() -> torch.Tensor:
    """4 landmarks 1.5 m outside the loop: one or two in view at a time."""
    return ring(4, LOOP_RADIUS + 1.5, phase=math.pi / 4)


def cluster_layout() -> torch.Tensor:
    """A square of 4 landmarks (2 m side) 1.5 m outside the loop's east side, a pair on its west
    side: four in view near the cluster, none on the north and south arcs."""
    square = torch.tensor([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]]) + torch.tensor([LOOP_RADIUS + 1.5, 0.0])
    return torch.cat([square, torch.tensor([[-(LOOP_RADIUS + 1.5), 1.0], [-(LOOP_RADIUS + 1.5), -1.0]])])


LAYOUTS = {"ring": ring_layout, "cluster": cluster_layout}
NOISES = {"default": 0.05, "x3": 0.15, "x7": 0.35}  # odometry v_std (m/s) = w_std (rad/s), as noise=default/x3/x7
WORLDS = {
    "default": {},
    "euler": {"integration": "euler"},
    "bias3": {"speed_bias_std": 0.03},
    "outliers": {"outlier_rate": 0.05},
}
WORLD_BIAS = "world"  # stands for the world's own speed_bias_std, as the config's interpolation tells the filter
# every setting spelt out, so that the table does not move when a default does
ESTIMATORS = {
    **{
        f"ekf_{jacobians}_{association}": (
            EKFSLAMLocaliser,
            # the standard EKF as it was before OC-EKF: no outlier gate, bias state or position noise;
            # the OC-EKF as `localiser=ekf_slam` now is: told the world's bias std (WORLD_BIAS)
            {
                "association": association,
                "jacobians": name,
                "reanchor_distance": 0.0 if name == "standard" else 1.0,
                "outlier_gate": 0.0 if name == "standard" else CHI2_2DOF_9999,
                "odometry_bias_std": 0.0 if name == "standard" else WORLD_BIAS,
                "position_noise_std": 0.0 if name == "standard" else 0.01,
                "confirm_sightings": 3,  # nearest: a landmark joins the map at its third sighting
            },
        )
        for jacobians, name in (("standard", "standard"), ("oc", "observability_constrained"))
        for association in ("known", "nearest")
    },
    # nearest association as it was before tentative landmarks: a landmark opens at its first sighting
    "ekf_oc_nearest_first_sight": (
        EKFSLAMLocaliser,
        {
            "association": "nearest",
            "jacobians": "observability_constrained",
            "reanchor_distance": 1.0,
            "outlier_gate": CHI2_2DOF_9999,
            "odometry_bias_std": WORLD_BIAS,
            "position_noise_std": 0.01,
            "confirm_sightings": 1,
        },
    ),
    # the OC-EKF with a bias state in every world, bias or not: robust to a bias nobody announced
    "ekf_oc_bias_prior_known": (
        EKFSLAMLocaliser,
        {
            "association": "known",
            "jacobians": "observability_constrained",
            "reanchor_distance": 1.0,
            "outlier_gate": CHI2_2DOF_9999,
            "odometry_bias_std": 0.03,
            "position_noise_std": 0.01,
        },
    ),
    **{
        f"{proposal}_P100_{association}": (
            ParticleFilterLocaliser,
            {
                "proposal": proposal,
                "association": association,
                "num_particles": 100,
                "motion_noise_scale": 1.25 if proposal == "fastslam2" else 1.0,
            },
        )
        for proposal in ("fastslam1", "fastslam2")
        for association in ("known", "nearest")
    },
    "dead_reckoning": (DeadReckoningLocaliser, {}),
}


def long_run(layout: str, noise: str, world: str, estimator: str, batch: int, steps: int, seed: int) -> dict:
    """One estimator on ``batch`` loops of ``steps`` steps: NEES shares, mean NEES, RMSE, map quality."""
    landmarks = LAYOUTS[layout]()
    odometry_std = NOISES[noise]
    scene = LongLoopScene(
        batch, landmarks, radius=LOOP_RADIUS, v_std=odometry_std, w_std=odometry_std, seed=seed, **WORLDS[world]
    )
    cls, kwargs = ESTIMATORS[estimator]
    if kwargs.get("odometry_bias_std") == WORLD_BIAS:
        kwargs = {**kwargs, "odometry_bias_std": WORLDS[world].get("speed_bias_std", 0.0)}
    extra = {"seed": seed} if cls is ParticleFilterLocaliser else {}  # the particle filter's own draws
    if cls in (EKFSLAMLocaliser, ParticleFilterLocaliser):
        extra["sensor_range"] = scene.sensor_range  # where a tentative landmark should have been seen
    localiser = cls(dt=scene.dt, v_std=odometry_std, w_std=odometry_std, **extra, **kwargs)
    localiser.start(
        torch.arange(batch),
        scene.pose.clone(),
        TensorDict({"landmark_range": torch.zeros(batch, len(landmarks))}, [batch]),
    )
    nees, error = [], []
    for _ in range(steps):
        measured = scene.step()
        localiser.update(measured)
        out = localiser.outputs(measured)
        nees.append(position_nees(out["pose_estimate"], scene.pose, out["pose_covariance"]))
        error.append(torch.linalg.vector_norm(out["pose_estimate"][:, :2] - scene.pose[:, :2], dim=-1))
    nees, error = torch.stack(nees), torch.stack(error)  # (T, B)
    inside = (nees <= CHI2_2DOF_95).double()  # a NaN (diverged) step counts as outside
    half = steps // 2
    result = {
        "nees_within_95_fraction": float(inside.mean()),
        "nees_within_95_first_half": float(inside[:half].mean()),
        "nees_within_95_second_half": float(inside[half:].mean()),
        "position_nees_mean": float(nees.double().nanmean()),
        "position_error_rmse": float(error.double().square().nanmean().sqrt()),
        "diverged_fraction": float((~torch.isfinite(error[-1]) | (error[-1] > 10.0)).double().mean()),
    }
    own_map = localiser.estimated_landmarks()
    if own_map is not None:
        quality = map_quality(*own_map, scene.landmarks, scene.mask, scene.times_observed)
        slots = float(quality["map_slots"].sum())
        result.update(
            {
                "landmarks_seen_enough_mean": float(quality["landmarks_seen_enough"].mean()),
                "landmarks_mapped_mean": float(quality["landmarks_mapped"].mean()),
                "duplicate_fraction": float(quality["duplicates"].sum()) / slots if slots else 0.0,
                "unmapped_seen_enough_total": float(quality["unmapped_seen_enough"].sum()),
                "landmark_error_mean": float(quality["landmark_error_sum"].sum()) / slots if slots else None,
            }
        )
    return result


def markdown(results: dict[str, dict]) -> str:
    headers = [
        "layout / noise / world",
        "estimator",
        "NEES <= 5.99 %: run",
        "1st half",
        "2nd half",
        "NEES mean",
        "RMSE m",
        "mapped / seen 3x",
        "duplicates %",
        "landmark error m",
    ]
    rows = []
    for name, r in results.items():
        condition, estimator = name.rsplit(" : ", 1)
        mapped = (
            f"{r['landmarks_mapped_mean']:.2f} / {r['landmarks_seen_enough_mean']:.2f}"
            if "landmarks_mapped_mean" in r
            else ""
        )
        duplicates = f"{100 * r['duplicate_fraction']:.1f}" if "duplicate_fraction" in r else ""
        landmark_error = f"{r['landmark_error_mean']:.2f}" if r.get("landmark_error_mean") is not None else ""
        rows.append(
            [
                condition,
                estimator,
                f"{100 * r['nees_within_95_fraction']:.1f}",
                f"{100 * r['nees_within_95_first_half']:.1f}",
                f"{100 * r['nees_within_95_second_half']:.1f}",
                f"{r['position_nees_mean']:.2f}",
                f"{r['position_error_rmse']:.3f}",
                mapped,
                duplicates,
                landmark_error,
            ]
        )
    return pipe_table(headers, rows)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="scene seed (1: the validation seed)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--steps", type=int, default=400, help="steps of 0.25 s")
    parser.add_argument("--layouts", nargs="*", default=list(LAYOUTS), choices=list(LAYOUTS))
    parser.add_argument("--noises", nargs="*", default=list(NOISES), choices=list(NOISES))
    parser.add_argument("--worlds", nargs="*", default=list(WORLDS), choices=list(WORLDS))
    parser.add_argument("--estimators", nargs="*", default=list(ESTIMATORS), choices=list(ESTIMATORS))
    parser.add_argument("--out", type=Path, default=None, help="write long_runs.json and .md here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    results = {}
    for layout in args.layouts:
        for noise in args.noises:
            for world in args.worlds:
                for estimator in args.estimators:
                    start = time.perf_counter()
                    result = long_run(layout, noise, world, estimator, args.batch, args.steps, args.seed)
                    result["wall_s"] = time.perf_counter() - start
                    results[f"{layout} / {noise} / {world} : {estimator}"] = result
    table = markdown(results)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "long_runs.json").write_text(json.dumps(results, indent=2))
        (args.out / "long_runs.md").write_text(table + "\n")
    print(table)
    return results


if __name__ == "__main__":
    main()
