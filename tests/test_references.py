"""References beside an evaluation: the same policy with the true pose, and planners, on the same episodes."""

import json

import pytest

from failsafe_nav.arguments import ConfigError, build_from
from failsafe_nav.config import load_config
from failsafe_nav.config.compose import compose_option
from failsafe_nav.reporting.references import (
    TRUE_POSE,
    evaluate_with_references,
    format_references,
    reference_configs,
)
from failsafe_nav.reporting.run_folder import METRICS

pytestmark = pytest.mark.slow  # four rollouts of the planner


def test_a_planner_against_itself_on_the_same_episodes_differs_by_nothing(tmp_path):
    cfg = load_config(
        [
            "agent=coastal_planner",
            "localiser=ekf_slam",
            "eval.episodes=12",
            "eval.stop_confidences=[0.8]",
            "recorder=none",
            "eval.references=[coastal_planner,seen_map_planner]",
        ]
    )
    summary = evaluate_with_references(cfg, build_from(cfg.agent), tmp_path)
    stored = json.loads((tmp_path / METRICS).read_text())["references"]
    assert set(stored) == {TRUE_POSE, "coastal_planner", "seen_map_planner"} and stored == summary["references"]
    itself = stored["coastal_planner"]
    # the same planner on the same episodes: the same success, a paired difference of exactly nothing
    assert itself["success_rate"] == summary["success_rate"]
    assert itself["paired_success_difference"] == {"episodes": 12, "mean": 0.0, "ci95": [0.0, 0.0]}
    assert itself["operating_points"][0]["rule"] == summary["stop_rules"]["operating_points"][0]["rule"]
    # the true pose: every stop is exact, no false goal; the paired difference is this run's minus it
    true_pose = stored[TRUE_POSE]
    assert true_pose["false_goal_rate"] == 0.0
    assert true_pose["paired_success_difference"]["mean"] == pytest.approx(
        100 * (summary["success_rate"] - true_pose["success_rate"])
    )
    assert (tmp_path / "references" / "seen_map_planner" / "episodes.csv").is_file()
    lines = format_references(stored).splitlines()
    assert lines[0].startswith("reference same policy, true pose: success ") and len(lines) == 3
    assert "this policy +0.0 points [+0.0, +0.0] paired over 12 episodes" in lines[1]


def test_under_the_true_pose_there_is_no_true_pose_reference_and_none_can_be_asked_twice():
    cfg = load_config(["agent=coastal_planner"])
    assert list(reference_configs(cfg)) == []  # the run's own localiser is the true pose
    cfg = load_config(["agent=coastal_planner", "localiser=ekf_slam", "eval.true_pose_reference=false"])
    assert list(reference_configs(cfg)) == []
    with pytest.raises(ConfigError, match="eval.references: no agent option 'kalman'"):
        compose_option("agent", "kalman", "eval.references")


def test_the_seen_map_planner_evaluates_from_the_command_line_on_a_map_file(tmp_path):
    from tests.helpers import run_main

    out = tmp_path / "eval"
    result = run_main(
        "failsafe_nav.evaluate",
        "agent=seen_map_planner",
        "localiser=ekf_slam",
        "map=file",
        "map.path=crossing",
        "eval.episodes=4",
        "eval.stop_confidences=[0.8]",
        "eval.references=[coastal_planner]",
        "recorder=none",
        f"hydra.run.dir={out}",
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("REFERENCE 4 episodes: success ")  # not an oracle: it has no map
    assert "reference coastal_planner: success " in result.stdout and "paired over 4 episodes" in result.stdout
    metrics = json.loads((out / METRICS).read_text())
    assert metrics["planner"] is True and metrics["oracle"] is False
    assert set(metrics["references"]) == {TRUE_POSE, "coastal_planner"}
