"""The report's figures: learning curves per arm and one evaluation episode per arm."""

from __future__ import annotations

import csv
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from failsafe_nav.evaluation.outcomes import OUTCOMES, outcome_of  # noqa: E402
from failsafe_nav.recording.rerun_recorder import confidence_ellipses  # noqa: E402
from failsafe_nav.recording.trace import load_trace_episode  # noqa: E402
from failsafe_nav.reporting.aggregate import AS_TRAINED, Run, arm_labels  # noqa: E402
from failsafe_nav.reporting.run_folder import TRAJECTORIES, UNDER  # noqa: E402

SCALARS = Path("logs") / "train" / "scalars" / "train"


def read_scalar(run: Path, name: str) -> dict[int, float]:
    """frames -> value of one CSV-logged training scalar ({} when the run has no CSV log)."""
    path = run / SCALARS / f"{name}.csv"
    if not path.is_file():
        return {}
    with path.open() as handle:
        return {int(float(step)): float(value) for step, value in csv.reader(handle) if step}


CURVE_AXES = {"frames": "training frames (env steps)", "episodes": "training episodes"}
TITLE_WIDTH = 48  # characters per line of a panel title: wrapped, never cut


def learning_curve(run: Path, x: str = "frames") -> tuple[np.ndarray, np.ndarray] | None:
    """Frames (or cumulative episodes) and the mean return of the episodes of each logging window."""
    returns, episodes = read_scalar(run, "episode_return"), read_scalar(run, "episodes")
    steps = sorted(set(returns) & set(episodes))
    if len(steps) < 2:
        return None
    along = np.array(steps, dtype=float) if x == "frames" else np.array([episodes[s] for s in steps])
    return along, np.array([returns[s] for s in steps])


def plot_learning_curves(runs: list[Run], path: Path, x: str = "frames") -> Path | None:
    """Average return against frames (arms compared at equal cost; ``x="episodes"`` for the paper's
    Fig. 6 axis), per arm: mean over seeds with a +-1 std band."""
    if x not in CURVE_AXES:
        raise ValueError(f"learning curves are drawn on frames or episodes, not {x!r}")
    labels = arm_labels(runs)
    fig, ax = plt.subplots(figsize=(8, 5))
    drawn = False
    for arm, label in labels.items():
        curves = [c for c in (learning_curve(run.path, x) for run in runs if run.arm_overrides == arm) if c is not None]
        if not curves:
            continue
        grid = np.linspace(0, min(c[0][-1] for c in curves), 200)
        values = np.stack([np.interp(grid, episodes, returns) for episodes, returns in curves])
        mean, std = values.mean(0), values.std(0)
        ax.plot(grid, mean, label=f"{label} ({len(curves)} seeds)")
        ax.fill_between(grid, mean - std, mean + std, alpha=0.2)
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xlabel(CURVE_AXES[x])
    ax.set_ylabel("average episode return (per logging window)")
    ax.set_title("Learning curves: mean over seeds, band = 1 std")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def trace_file(run: Run, evaluation: str) -> Path:
    return run.path / TRAJECTORIES if evaluation == AS_TRAINED else run.path / UNDER / evaluation / TRAJECTORIES


def episode_outcome(data: dict[str, np.ndarray]) -> str:
    """How a traced episode ended, in the words of OUTCOMES, from its last step's ``success`` and
    ``termination`` cause (the rule :func:`~failsafe_nav.evaluation.outcomes.classify` applies)."""
    if "termination" not in data:  # traces written before the reward recorded why episodes ended
        return "unknown (trace without termination causes)"
    index = outcome_of(torch.as_tensor(data["success"][-1]), torch.as_tensor(data["termination"][-1]))
    return OUTCOMES[int(index)].replace("_", " ")


def plot_trajectories(
    runs: list[Run], evaluation: str, episode: int, path: Path, landmark_radius: float = 1.0
) -> Path | None:
    """The same evaluation episode for each arm (first seed): landmarks and their discs, goal,
    true path (blue) and estimated path (red) with the estimated landmarks (red crosses)."""
    labels = arm_labels(runs)
    panels = []
    for arm, label in labels.items():
        members = sorted((run for run in runs if run.arm_overrides == arm), key=lambda run: run.seed)
        member = next((run for run in members if trace_file(run, evaluation).is_file()), None)
        if member is not None:
            panels.append(
                (f"{label} (seed {member.seed})", load_trace_episode(trace_file(member, evaluation), episode))
            )
    if not panels:
        return None
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 4.8), squeeze=False)
    for ax, (title, data) in zip(axes[0], panels):
        landmarks = data["landmarks"][data["landmark_mask"]]
        for x, y in landmarks:
            ax.add_patch(plt.Circle((x, y), landmark_radius, color="0.85", zorder=0))
        ax.scatter(landmarks[:, 0], landmarks[:, 1], s=6, c="0.3", zorder=1)
        ax.plot(*data["pose"][:, :2].T, c="tab:blue", lw=1.5, label="true")
        ax.plot(*data["pose_estimate"][:, :2].T, c="tab:red", lw=1.2, ls="--", label="estimate")
        if "estimated_landmarks" in data:
            known = data["estimated_known"][-1]
            ax.scatter(
                *data["estimated_landmarks"][-1][known].T,
                marker="x",
                c="tab:red",
                s=18,
                lw=1,
                label="estimated landmarks",
            )
        if "pose_covariance" in data:  # the belief's 95% ellipse at the last step
            last = data["pose_estimate"][-1:, :2]
            outline = confidence_ellipses(last, data["pose_covariance"][-1:, :2, :2])[0]
            ax.plot(*outline.T, c="tab:red", lw=0.8, label="95% belief, last step")
        ax.scatter(*data["pose"][0, :2], marker="o", c="k", s=25, zorder=3, label="start")
        ax.scatter(*data["goal"], marker="*", c="tab:green", s=160, zorder=3, label="goal")
        outcome = episode_outcome(data)
        ax.set_title(textwrap.fill(f"{title}: {outcome} after {len(data['pose']) - 1} steps", TITLE_WIDTH), fontsize=8)
        ax.set_aspect("equal")
        x0, y0, x1, y1 = data["bounds"]
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
    axes[0][0].legend(fontsize=7, loc="lower left")
    where = "under its training localiser" if evaluation == AS_TRAINED else f"under the {evaluation.replace('_', ' ')}"
    fig.suptitle(f"Evaluation episode {episode} {where}", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
