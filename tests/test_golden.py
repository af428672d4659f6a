"""Behaviour kept through refactors: two seeded runs (DQN under EKF-SLAM, PPO under the true pose)
give the metrics recorded in ``tests/data/golden_metrics.json`` bit for bit (floats compared exactly).

The record was taken at commit 7ce08a2 (after the declared-arrival work landed, before the config
house moved). A deliberate change of behaviour rewrites it: ``python -m tests.test_golden --write``,
and the commit says why. New arguments join the recorded config by hand when the metrics stay
bit-identical (EKF-SLAM's tentative-landmark keys, issue 28: nearest association only; the
root's `teacher: null` and PPO's `asymmetric_critic`, `privileged_nearest`, issue 26); the stop rules'
`validation_rules` (2026-12-23) were added with ``--write``, every other value unchanged; so were the
per-rule `declarable_rate`, `calibration_error` and `reliability` (issue 38), which replace the pooled
`reliability`, and `stop_ceiling` renamed `closest_believed_approach_inside` (same values); and the
`references` (the true-pose one) with their `eval` keys, every other value unchanged; by hand, the
metrics bit for bit, `train.select_by`, `train.evaluate_at_frames`, DQN's `action_mask` keys and
the metrics' `selected_by` (issue 40); by hand, the metrics bit for bit, `env.observe_map`,
`env.map_range`, `reward.clearance_cost` and `reward.clearance` (issue 40, off by default); by hand,
the metrics bit for bit, `agent.adam: foreach` (issue 39, 2026-12-25: the new default, fused Adam,
rounds otherwise, so the DQN record pins foreach and ``dqn_ekf_slam_fused_adam`` records the default,
written with ``--write dqn_ekf_slam_fused_adam``).
"""

import json
import sys
from pathlib import Path

import pytest

from failsafe_nav import load_config
from failsafe_nav.training.trainer import Trainer
from tests.helpers import quiet_overrides

pytestmark = pytest.mark.slow

GOLDEN = Path(__file__).parent / "data" / "golden_metrics.json"
# wall-clock figures and where the run was written vary between runs by design
VARYING = {"train_seconds", "train_frames_per_s", "output_dir"}

RUNS = {
    # torch's foreach Adam, as every run before 2026-12-25 (the record of 7ce08a2 stands)
    "dqn_ekf_slam": ("localiser=ekf_slam", "reward.goal_confidence=0.5", "agent.adam=foreach"),
    # the default fused Adam since then, recorded at its introduction
    "dqn_ekf_slam_fused_adam": ("localiser=ekf_slam", "reward.goal_confidence=0.5"),
    "ppo_ground_truth": (
        "agent=ppo",
        "train.frames_per_batch=512",
        "agent.minibatch_size=128",
        "agent.epochs=2",
        "eval.stop_confidences=[0.5,0.9]",
    ),
}


def metrics_of(run_dir: Path, overrides) -> dict:
    extra = list(overrides)
    base = quiet_overrides(run_dir, "recorder=none", *extra)
    if "agent=ppo" in extra:  # PPO has no replay buffer or random warm-up
        replay_keys = ("agent.init_random_frames", "agent.buffer_size", "agent.batch_size", "agent.updates_per_batch")
        base = [o for o in base if not o.startswith(replay_keys)]
    Trainer(load_config(base), run_dir).train()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    return {k: v for k, v in metrics.items() if k not in VARYING}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_seeded_run_reproduces_the_recorded_metrics(tmp_path, name):
    recorded = json.loads(GOLDEN.read_text())[name]
    measured = metrics_of(tmp_path, RUNS[name])
    # the resolved config first: a default that drifted shows here by key
    assert measured.pop("config") == recorded.pop("config")
    assert measured == recorded


if __name__ == "__main__" and "--write" in sys.argv:  # --write [NAME ...]: those runs (default: all)
    import tempfile

    names = sys.argv[sys.argv.index("--write") + 1 :] or sorted(RUNS)
    record = json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}
    with tempfile.TemporaryDirectory() as folder:
        record.update({name: metrics_of(Path(folder) / name, RUNS[name]) for name in names})
    GOLDEN.write_text(json.dumps(dict(sorted(record.items())), indent=1) + "\n")
    print(f"wrote {', '.join(names)} into {GOLDEN}")
