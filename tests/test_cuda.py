"""The same chain on CUDA (skipped where there is none)."""

import pytest
import torch

from failsafe_nav import load_config, make_env

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")


@pytest.mark.parametrize(
    "localiser",
    [
        "ground_truth",
        "dead_reckoning",
        "particle_filter localiser.proposal=fastslam1",
        "particle_filter localiser.proposal=fastslam2",
        "ekf_slam",
        "ekf_slam localiser.association=nearest",
    ],
)
def test_full_chain_runs_on_cuda_and_matches_cpu_shapes(localiser):
    name, *extra = localiser.split()
    cfg = load_config(["device=cuda", f"localiser={name}", *extra])
    env = make_env(cfg, num_envs=64)
    td = env.rollout(50, break_when_any_done=False)
    assert td.device.type == "cuda"
    assert td["next", "observation"].shape == (64, 50, 74)
    assert torch.isfinite(td["next", "observation"]).all()
    assert td["next", "pose_covariance"].shape == (64, 50, 3, 3) and torch.isfinite(td["next", "pose_covariance"]).all()


@pytest.mark.parametrize("localiser", ["ekf_slam", "particle_filter"])
def test_localiser_on_cuda_matches_cpu(localiser):
    """Same scripted loop on both devices: the estimates agree (EKF: deterministic; filter: its own
    CUDA random stream differs, so only the accuracy is compared)."""
    from tensordict import TensorDict

    from failsafe_nav.localisation import EKFSLAMLocaliser, ParticleFilterLocaliser
    from failsafe_nav.testing.scenes import LoopScene, loop_landmarks

    make = (
        (lambda: EKFSLAMLocaliser())
        if localiser == "ekf_slam"
        else (lambda: ParticleFilterLocaliser(proposal="fastslam2"))
    )
    scene = LoopScene(16, loop_landmarks(), seed=1)
    cpu, gpu = make(), make().cuda()
    empty = TensorDict({"landmark_range": torch.zeros(16, 8)}, [16])
    cpu.start(torch.arange(16), scene.pose.clone(), empty)
    gpu.start(torch.arange(16, device="cuda"), scene.pose.cuda(), empty.cuda())
    errors = {"cpu": [], "cuda": []}
    for _ in range(200):
        measured = scene.step()
        cpu.update(measured)
        gpu.update(measured.cuda())
        errors["cpu"].append((cpu.outputs(None)["pose_estimate"][:, :2] - scene.pose[:, :2]).norm(dim=-1).mean())
        errors["cuda"].append((gpu.outputs(None)["pose_estimate"].cpu()[:, :2] - scene.pose[:, :2]).norm(dim=-1).mean())
    if localiser == "ekf_slam":
        torch.testing.assert_close(
            gpu.outputs(None)["pose_covariance"].cpu(), cpu.outputs(None)["pose_covariance"], atol=1e-5, rtol=1e-4
        )
    assert float(torch.stack(errors["cuda"]).mean()) < 2 * float(torch.stack(errors["cpu"]).mean()) + 0.02


def test_training_steps_on_cuda(tmp_path):
    from failsafe_nav.training.trainer import Trainer
    from tests.helpers import quiet_overrides

    summary = Trainer(load_config(quiet_overrides(tmp_path, "device=cuda")), tmp_path).train()
    assert summary["train_frames"] == 2048


@pytest.mark.parametrize("localiser, bound", [("ground_truth", 0), ("ekf_slam", 1), ("particle_filter", 1)])
def test_cuda_sync_debug_mode_agrees_with_the_host_read_bound(localiser, bound):
    """The cross-check of the CPU host-read counter: the synchronisations CUDA itself reports from
    this package's code per steady-state step."""
    from failsafe_nav.tools.bench_device import cuda_syncs_per_step

    env = make_env(load_config(["device=cuda", f"localiser={localiser}"]), num_envs=64)
    assert cuda_syncs_per_step(env, steps=10) <= bound
