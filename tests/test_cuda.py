"""The same chain on CUDA (skipped where there is none)."""

import pytest
import torch

from failsafe_nav import load_config, make_env

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")


@pytest.mark.parametrize("localiser", ["ground_truth", "particle_filter"])
def test_full_chain_runs_on_cuda_and_matches_cpu_shapes(localiser):
    cfg = load_config(["device=cuda", f"localiser={localiser}"])
    env = make_env(cfg, num_envs=64)
    td = env.rollout(50, break_when_any_done=False)
    assert td.device.type == "cuda"
    assert td["next", "observation"].shape == (64, 50, 74)
    assert torch.isfinite(td["next", "observation"]).all()


def test_training_steps_on_cuda(tmp_path):
    from failsafe_nav.training.trainer import Trainer
    from tests.conftest import quiet_overrides

    summary = Trainer(load_config(quiet_overrides(tmp_path, "device=cuda")), tmp_path).train()
    assert summary["train_frames"] == 2048
