"""The teacher's arithmetic kept through refactors: seeded tiny teacher runs of DQN, DRQN and PPO
(schedule, ADVISOR, ADVISOR keeping the RL loss, DAgger alone) end with the weights and metrics
recorded in ``tests/data/teacher_golden.json``, bit for bit. Each run anneals the DAgger mixture and
the imitation weight inside its frames (to 0, but DAgger alone's), so every branch of the imitation
term runs. Recorded at 703fe23, before the teacher left the agents (issue 41); a deliberate change
rewrites it: ``python -m tests.test_teacher_golden --write``, and the commit says why. The DQN and
DRQN runs pin ``agent.adam=foreach``, the kernel of the record (fused Adam, the default since
2026-12-25, rounds otherwise; the teacher's arithmetic does not depend on it). DRQN's
weights round otherwise on an AMD EPYC than on the machine of the record (the same digest at
4ad5461 and after it there, every other run and metric equal): ``actor_elsewhere`` keeps that digest
(``--write`` drops it: rerun on the other machine to add it back)."""

import hashlib
import json
import sys
from pathlib import Path

import pytest
import torch

from failsafe_nav import load_config
from failsafe_nav.training.trainer import Trainer
from tests.helpers import quiet_overrides

pytestmark = pytest.mark.slow

GOLDEN = Path(__file__).parent / "data" / "teacher_golden.json"
ANNEALED = [
    "recorder=none",
    "teacher=coastal_planner",
    "train.total_frames=3072",
    "teacher.beta_anneal_frames=1024",
    "teacher.weight_anneal_frames=2048",
    "eval.episodes=4",
    "eval.trace_episodes=0",
]
PPO = ["agent=ppo", "agent.minibatch_size=128", "agent.epochs=2", "agent.hidden_sizes=[32,32]"]
DRQN = [
    "agent=drqn",
    "agent.hidden_size=16",
    "agent.batch_size=4",
    "agent.buffer_size=2048",
    "agent.init_random_frames=512",
    "agent.updates_per_batch=2",
    "agent.sequence_length=16",
]
RUNS = {
    "dqn_schedule": [],
    "dqn_advisor": ["teacher.weighting=advisor"],
    "dqn_advisor_keeps_rl": ["teacher.weighting=advisor", "teacher.advisor_keeps_rl=true"],
    "dqn_dagger_only": ["teacher=coastal_planner_dagger_only", "teacher.beta_anneal_frames=1024"],
    "drqn_schedule": DRQN,
    "ppo_schedule": PPO,
    "ppo_advisor": [*PPO, "teacher.weighting=advisor"],
}
DQN_ONLY = ("agent.init_random", "agent.buffer", "agent.batch_size", "agent.hidden", "agent.updates_per_batch")


def overrides_of(run_dir: Path, name: str) -> list[str]:
    base = quiet_overrides(run_dir)
    if not name.startswith("dqn"):  # their own sizes (PPO: no replay buffer)
        base = [o for o in base if not o.startswith(DQN_ONLY)]
    if not name.startswith("ppo"):  # the Adam kernel of the record (fused, the default since, rounds otherwise)
        base = [*base, "agent.adam=foreach"]
    return [*base, *ANNEALED, *RUNS[name]]


def digest(tensors: dict) -> str:
    """The SHA-256 of a state dict's tensors (names, dtypes, shapes and bytes, in order)."""
    sha = hashlib.sha256()
    for key, value in tensors.items():
        sha.update(key.encode())
        if isinstance(value, torch.Tensor):
            sha.update(f"{value.dtype}{tuple(value.shape)}".encode())
            sha.update(value.detach().cpu().contiguous().numpy().tobytes())
    return sha.hexdigest()


def fingerprint(run_dir: Path, name: str) -> dict:
    trainer = Trainer(load_config(overrides_of(run_dir, name)), run_dir)
    summary = trainer.train()
    return {
        "actor": digest(trainer.agent.actor.state_dict()),
        "updates": trainer.updates,
        "success_rate": summary["success_rate"],
        "mean_return": summary["mean_return"],
        "validation_success_rate": summary["validation_success_rate"],
    }


@pytest.mark.parametrize("name", sorted(RUNS))
def test_a_seeded_teacher_run_ends_with_the_recorded_weights(tmp_path, name):
    recorded = json.loads(GOLDEN.read_text())[name]
    # the same code rounds DRQN's recurrent network otherwise on another CPU (an AMD EPYC against the
    # machine of the record): each digest seen for one commit's code is kept
    elsewhere = recorded.pop("actor_elsewhere", [])
    measured = fingerprint(tmp_path, name)
    if measured["actor"] in elsewhere:
        measured["actor"] = recorded["actor"]
    assert measured == recorded


if __name__ == "__main__" and sys.argv[1:] == ["--write"]:
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        record = {name: fingerprint(Path(folder) / name, name) for name in sorted(RUNS)}
    GOLDEN.write_text(json.dumps(record, indent=1) + "\n")
    print(json.dumps(record, indent=1))
