"""Rerun ``.rrd`` recordings of traced evaluation episodes, one file per episode."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr

from failsafe_nav.localisation.map_quality import map_quality
from failsafe_nav.localisation.uncertainty import CHI2_2DOF_95
from failsafe_nav.recording.blueprint import default_blueprint
from failsafe_nav.transforms.reward import TERMINATION_CAUSES

if TYPE_CHECKING:  # recording reads evaluation's traces; it never imports evaluation at run time
    from failsafe_nav.recording.trace import EpisodeTrace

TRUE_COLOUR = (40, 110, 230)
ESTIMATE_COLOUR = (220, 40, 40)
LANDMARK_COLOUR = (90, 90, 90)
OBSTACLE_COLOUR = (120, 120, 120, 90)
GOAL_COLOUR = (30, 170, 60)
PARTICLE_COLOUR = (230, 120, 40, 140)
RAY_COLOUR = (40, 110, 230, 90)
CROSS_HALF = 0.3  # m, half the arm of an estimated-landmark cross
ELLIPSE_COLOUR = (220, 40, 40, 160)
ELLIPSE_POINTS = 48


def confidence_ellipses(centres: np.ndarray, covariances: np.ndarray, chi2: float = CHI2_2DOF_95) -> np.ndarray:
    """Closed outlines (T, ELLIPSE_POINTS + 1, 2) of the ``chi2`` confidence ellipses of 2-D
    Gaussians with ``centres`` (T, 2) and position ``covariances`` (T, 2, 2) (95% by default)."""
    values, vectors = np.linalg.eigh(covariances.astype(np.float64))
    radii = np.sqrt(np.clip(values, 0, None) * chi2)  # (T, 2)
    angle = np.linspace(0, 2 * np.pi, ELLIPSE_POINTS + 1)
    circle = np.stack([np.cos(angle), np.sin(angle)], -1)  # (E, 2)
    outline = np.einsum("tij,tj,ej->tei", vectors, radii, circle)
    return (centres[:, None, :] + outline).astype(np.float32)


def crosses(points: np.ndarray, half: float = CROSS_HALF) -> list[np.ndarray]:
    """Two short strips per point: the paper's red crosses."""
    strips = []
    for x, y in points:
        strips.append(np.array([[x - half, y - half], [x + half, y + half]], dtype=np.float32))
        strips.append(np.array([[x - half, y + half], [x + half, y - half]], dtype=np.float32))
    return strips


def map_quality_series(episode: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per step, the localiser's map against the true landmarks (see :func:`map_quality`): landmarks
    seen three times, mapped, duplicates and mean landmark error (m, NaN while the map is empty)."""
    import torch

    steps = len(episode["pose"])
    quality = map_quality(
        torch.as_tensor(episode["estimated_landmarks"]),
        torch.as_tensor(episode["estimated_known"]),
        torch.as_tensor(episode["landmarks"])[None].expand(steps, -1, -1),
        torch.as_tensor(episode["landmark_mask"])[None].expand(steps, -1),
        torch.as_tensor(np.cumsum(episode["visible"], 0)),
    )
    slots = quality["map_slots"].numpy()
    with np.errstate(invalid="ignore", divide="ignore"):
        error = np.where(slots > 0, quality["landmark_error_sum"].numpy() / slots, np.nan)
    return {
        "map/landmarks_seen_3x": quality["landmarks_seen_enough"].numpy(),
        "map/landmarks_mapped": quality["landmarks_mapped"].numpy(),
        "map/duplicates": quality["duplicates"].numpy(),
        "map/landmark_error_mean": error,
    }


def events(episode: dict[str, np.ndarray], outcome: str) -> list[tuple[int, str, str]]:
    """(step, level, text) log entries: lost starts and ends, collision, believed arrival, the end."""
    out: list[tuple[int, str, str]] = []
    lost = episode["lost"]
    for step in range(1, len(lost)):
        if lost[step] and not lost[step - 1]:
            out.append((step, "WARN", "lost: the reward's lost case holds (too few landmarks, or the belief too wide)"))
        elif lost[step - 1] and not lost[step]:
            out.append((step, "INFO", "landmarks back in view"))
        if episode["collision"][step]:
            out.append((step, "ERROR", "collision with a landmark or the map bounds"))
        if episode["reached_goal"][step]:
            out.append((step, "INFO", "goal reached (believed)"))
    last = len(lost) - 1
    level = "INFO" if outcome == "success" else "ERROR"
    verdict = "success" if outcome == "success" else f"failure ({outcome})"
    cause = f", ended by {TERMINATION_CAUSES[int(episode['termination'][-1])]}" if "termination" in episode else ""
    if "estimated_landmarks" in episode:
        final = {name: values[-1] for name, values in map_quality_series(episode).items()}
        out.append(
            (
                last,
                "INFO",
                f"map: {final['map/landmarks_mapped']:.0f} landmarks mapped of "
                f"{final['map/landmarks_seen_3x']:.0f} seen three times, {final['map/duplicates']:.0f} duplicates, "
                f"mean landmark error {final['map/landmark_error_mean']:.2f} m",
            )
        )
    out.append((last, level, f"episode over after {last} steps: {verdict}{cause}"))
    return out


class RerunRecorder:
    """Writes each traced episode to ``<folder>/episode_<i>.rrd`` with a distinct recording id.

    Static: landmarks, their obstacle discs (``landmark_radius`` m), the goal, the map bounds.
    Timeline ``step``: true (blue) and estimated (red) pose and path so far, particles, the
    estimated landmarks (red crosses), rays to visible landmarks, events as text log entries and
    the believed position's 95% ellipse, the time series position error (m), pose_uncertainty
    (m), position NEES with its 5.99 bound (95% of chi-square, 2 dof), effective sample size and reward,
    and where the localiser keeps a map its quality (landmarks seen three times, mapped, duplicates,
    mean landmark error; the final figures also as the last event).
    Everything per step is sent in columns (one call per entity), so recording costs little
    next to the episodes themselves.
    """

    def __init__(
        self,
        episodes: int = 5,
        particles: bool = True,
        rays: bool = True,
        landmark_radius: float = 1.0,
        application_id: str = "failsafe_nav",
    ):
        self.episodes = int(episodes)
        self.particles, self.rays = bool(particles), bool(rays)
        self.landmark_radius = float(landmark_radius)
        self.application_id = application_id

    def write(self, trace: EpisodeTrace, outcomes: Sequence[str], folder: str | Path) -> list[Path]:
        """One file per traced episode up to ``episodes``; ``outcomes`` name each episode's outcome."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for index in range(min(self.episodes, trace.episodes)):
            path = folder / f"episode_{index:03d}.rrd"
            self.write_episode(trace.episode(index), outcomes[index], path, index)
            paths.append(path)
        return paths

    def write_episode(self, episode: dict[str, np.ndarray], outcome: str, path: Path, index: int = 0) -> None:
        rec = rr.RecordingStream(self.application_id, recording_id=f"episode-{index:03d}-{uuid.uuid4().hex[:12]}")
        rec.save(str(path), default_blueprint=default_blueprint(particles="effective_sample_size" in episode))
        try:
            self._log_static(rec, episode)
            self._log_steps(rec, episode, outcome)
        finally:
            rec.disconnect()

    def _log_static(self, rec: rr.RecordingStream, episode: dict[str, np.ndarray]) -> None:
        landmarks = episode["landmarks"][episode["landmark_mask"]]
        rec.log("world/landmarks", rr.Points2D(landmarks, radii=0.12, colors=LANDMARK_COLOUR), static=True)
        rec.log(
            "world/obstacles",
            rr.Points2D(landmarks, radii=self.landmark_radius, colors=OBSTACLE_COLOUR, draw_order=-1.0),
            static=True,
        )
        rec.log(
            "world/goal", rr.Points2D(episode["goal"][None], radii=0.5, colors=GOAL_COLOUR, labels="goal"), static=True
        )
        x0, y0, x1, y1 = episode["bounds"]
        box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], dtype=np.float32)
        rec.log("world/bounds", rr.LineStrips2D([box], colors=LANDMARK_COLOUR, radii=0.05), static=True)

    def _log_steps(self, rec: rr.RecordingStream, episode: dict[str, np.ndarray], outcome: str) -> None:
        steps = len(episode["pose"])
        time = [rr.TimeColumn("step", sequence=np.arange(steps))]
        for name, key, colour in (("true", "pose", TRUE_COLOUR), ("estimate", "pose_estimate", ESTIMATE_COLOUR)):
            pose = episode[key].astype(np.float32)
            rec.send_columns(
                f"world/robot/{name}",
                indexes=time,
                columns=rr.Points2D.columns(
                    positions=pose[:, :2],
                    radii=np.full(steps, 0.25, np.float32),
                    colors=np.tile(np.array(colour, np.uint8), (steps, 1)),
                ),
            )
            heading = 0.8 * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
            rec.send_columns(
                f"world/robot/{name}_heading",
                indexes=time,
                columns=rr.Arrows2D.columns(
                    origins=pose[:, :2], vectors=heading, colors=np.tile(np.array(colour, np.uint8), (steps, 1))
                ),
            )
            rec.send_columns(
                f"world/path/{name}",
                indexes=time,
                columns=rr.LineStrips2D.columns(
                    strips=[pose[: t + 1, :2] for t in range(steps)],
                    colors=np.tile(np.array(colour, np.uint8), (steps, 1)),
                    radii=np.full(steps, 0.06, np.float32),
                ),
            )
        if self.particles and "particles" in episode:
            cloud = episode["particles"][..., :2].astype(np.float32)
            rec.send_columns(
                "world/particles",
                indexes=time,
                columns=rr.Points2D.columns(positions=cloud.reshape(-1, 2)).partition([cloud.shape[1]] * steps),
            )
            rec.log("world/particles", rr.Points2D.from_fields(radii=0.05, colors=PARTICLE_COLOUR), static=True)
        if "pose_covariance" in episode:
            ellipses = confidence_ellipses(episode["pose_estimate"][:, :2], episode["pose_covariance"][:, :2, :2])
            rec.send_columns(
                "world/robot/estimate_95",
                indexes=time,
                columns=rr.LineStrips2D.columns(
                    strips=list(ellipses),
                    colors=np.tile(np.array(ELLIPSE_COLOUR, np.uint8), (steps, 1)),
                    radii=np.full(steps, 0.03, np.float32),
                ),
            )
        if "estimated_landmarks" in episode:
            per_step = [
                crosses(means[known])
                for means, known in zip(episode["estimated_landmarks"], episode["estimated_known"])
            ]
            rec.send_columns(
                "world/estimated_landmarks",
                indexes=time,
                columns=rr.LineStrips2D.columns(strips=[strip for step in per_step for strip in step]).partition(
                    [len(step) for step in per_step]
                ),
            )
            rec.log(
                "world/estimated_landmarks",
                rr.LineStrips2D.from_fields(colors=ESTIMATE_COLOUR, radii=0.04),
                static=True,
            )
        if self.rays:
            landmarks = episode["landmarks"]
            rays = [
                [np.stack([pose[:2], landmarks[j]]).astype(np.float32) for j in np.flatnonzero(visible)]
                for pose, visible in zip(episode["pose"], episode["visible"])
            ]
            rec.send_columns(
                "world/rays",
                indexes=time,
                columns=rr.LineStrips2D.columns(strips=[ray for step in rays for ray in step]).partition(
                    [len(step) for step in rays]
                ),
            )
            rec.log("world/rays", rr.LineStrips2D.from_fields(colors=RAY_COLOUR, radii=0.02), static=True)
        error = np.linalg.norm(episode["pose_estimate"][:, :2] - episode["pose"][:, :2], axis=-1)
        series = {"localisation/position_error": error, "reward/reward": episode["reward"]}
        for key, group in (("pose_uncertainty", "localisation"), ("effective_sample_size", "filter")):
            if key in episode:
                series[f"{group}/{key}"] = episode[key]
        if "estimated_landmarks" in episode:
            series.update(map_quality_series(episode))
        if "position_nees" in episode and np.isfinite(episode["position_nees"]).any():
            series["consistency/position_nees"] = episode["position_nees"]
            series["consistency/bound_95"] = np.full(steps, CHI2_2DOF_95)
        for name, values in series.items():
            rec.send_columns(
                f"metrics/{name}", indexes=time, columns=rr.Scalars.columns(scalars=values.astype(np.float64))
            )
        entries = events(episode, outcome)
        rec.send_columns(
            "events",
            indexes=[rr.TimeColumn("step", sequence=[step for step, _, _ in entries])],
            columns=rr.TextLog.columns(text=[text for _, _, text in entries], level=[level for _, level, _ in entries]),
        )
