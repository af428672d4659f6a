"""Long runs with few landmarks: OC-EKF against the standard EKF, the map-quality figures, the table."""

import json

import pytest
import torch

from failsafe_nav.localisation.map_quality import map_quality, summarise_map_quality
from failsafe_nav.tools import long_runs


def test_oc_ekf_stays_consistent_where_the_standard_ekf_grows_overconfident():
    # 200 steps (50 s) round 4 landmarks at 7x the odometry noise: the standard EKF's share inside
    # the 95% bound falls from the first half to the second (spurious heading information); the
    # OC-EKF's stays near 95% with a lower error
    standard = long_runs.long_run("ring", "x7", "default", "ekf_standard_known", 16, 200, 2)
    oc = long_runs.long_run("ring", "x7", "default", "ekf_oc_known", 16, 200, 2)
    assert standard["nees_within_95_second_half"] < 0.8 < 0.9 < oc["nees_within_95_second_half"]
    assert oc["nees_within_95_fraction"] > standard["nees_within_95_fraction"] + 0.08
    assert 1.5 < oc["position_nees_mean"] < 3.0 < standard["position_nees_mean"]
    assert oc["position_error_rmse"] < standard["position_error_rmse"]
    assert oc["landmarks_mapped_mean"] == oc["landmarks_seen_enough_mean"] == 4.0 and oc["duplicate_fraction"] == 0


def test_map_quality_counts_mapped_duplicates_unmapped_and_error():
    landmarks = torch.tensor([[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [5.0, 5.0]]])
    mask = torch.tensor([[True, True, True, False]])  # the fourth slot is no landmark
    observed = torch.tensor([[5, 3, 2, 9]])
    # slots: two near landmark 0 (one a duplicate), one near landmark 2, one unused far away
    means = torch.tensor([[[0.1, 0.0], [0.0, -0.3], [0.0, 10.2], [5.0, 5.0]]])
    used = torch.tensor([[True, True, True, False]])
    quality = map_quality(means, used, landmarks, mask, observed)
    assert {k: float(v) for k, v in quality.items()} == pytest.approx(
        {
            "landmarks_seen": 3.0,
            "landmarks_seen_enough": 2.0,
            "map_slots": 3.0,
            "landmarks_mapped": 2.0,
            "duplicates": 1.0,
            "unmapped_seen_enough": 1.0,  # landmark 1, seen 3 times, has no slot
            "landmark_error_sum": 0.1 + 0.3 + 0.2,
        }
    )
    summary = summarise_map_quality(quality)
    assert summary["duplicate_fraction"] == pytest.approx(1 / 3)
    assert summary["landmark_error_mean"] == pytest.approx(0.2)


def test_the_table_command_writes_json_and_markdown(tmp_path):
    results = long_runs.main(
        ["--batch", "2", "--steps", "12", "--layouts", "cluster", "--noises", "default", "--worlds", "bias3"]
        + ["--estimators", "ekf_oc_nearest", "dead_reckoning", "--out", str(tmp_path)]
    )
    assert set(results) == {"cluster / default / bias3 : ekf_oc_nearest", "cluster / default / bias3 : dead_reckoning"}
    saved = json.loads((tmp_path / "long_runs.json").read_text())
    assert saved["cluster / default / bias3 : ekf_oc_nearest"]["landmarks_seen_enough_mean"] >= 0
    assert "landmark_error_mean" not in saved["cluster / default / bias3 : dead_reckoning"]
    assert (tmp_path / "long_runs.md").read_text().count("\n") == 4
