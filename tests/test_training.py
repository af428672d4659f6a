import pytest
import torch
from tensordict import TensorDict
from torchrl.data.postprocs import MultiStep

from failsafe_nav.agents.dqn import n_step_transitions


def test_n_step_transitions_before_a_terminal_step_are_terminal():
    T = 8
    done = torch.zeros(1, T, 1, dtype=torch.bool)
    done[0, 4] = True  # the episode ends at step 4; a new one starts at step 5
    reward = torch.arange(T, dtype=torch.float32).view(1, T, 1)
    data = TensorDict(
        {
            "observation": torch.arange(T, dtype=torch.float32).view(1, T, 1),
            "action": torch.zeros(1, T, dtype=torch.long),
            "next": {
                "observation": torch.arange(1, T + 1, dtype=torch.float32).view(1, T, 1),
                "reward": reward,
                "done": done,
                "terminated": done.clone(),
            },
        },
        [1, T],
    )
    out = n_step_transitions(data, MultiStep(gamma=0.5, n_steps=3))
    steps = out["steps_to_next_obs"][0].tolist()
    assert steps[:5] == [3, 3, 3, 2, 1]
    assert out["next", "terminated"][0, :, 0].tolist() == [False, False, True, True, True, False, False, False]
    assert out["next", "observation"][0, 2, 0] == 5.0  # the terminal observation of step 4
    torch.testing.assert_close(out["next", "reward"][0, 2, 0], torch.tensor(2 + 0.5 * 3 + 0.25 * 4))


@pytest.mark.slow
def test_the_belief_arm_trains_end_to_end_and_its_policy_loads_with_the_larger_state(tmp_path):
    import json

    from failsafe_nav import load_config, make_env
    from failsafe_nav.training.checkpoint import load_policy
    from failsafe_nav.training.trainer import Trainer
    from tests.helpers import quiet_overrides

    cfg = load_config(quiet_overrides(tmp_path, "arm=belief", "localiser=ekf_slam", "recorder=none"))
    summary = Trainer(cfg, tmp_path).train()
    assert summary["train_frames"] == 2048 and summary["position_nees_mean"] > 0
    env = make_env(cfg, num_envs=3)
    assert env.observation_spec["observation"].shape == (3, 76)
    policy = load_policy(tmp_path, env=env)
    td = env.rollout(5, policy)
    spread = td["next", "observation"][..., -2]
    assert bool(((spread >= 0) & (spread <= 1)).all()) and float(spread.max()) > 0
    assert bool((td["next", "observation"][..., -1] == 1).all())  # EKF-SLAM has no particles: fraction 1
    assert json.loads((tmp_path / "metrics.json").read_text())["config"]["reward"]["goal_confidence"] == 0.5


@pytest.mark.parametrize(("requested", "limit", "expected"), [(2, "1", 1), (2, "", 2), (1, "4", 1), (3, "x", 3)])
def test_torch_threads_follow_the_config_capped_by_omp_num_threads(monkeypatch, requested, limit, expected):
    from failsafe_nav.pipeline import set_torch_threads

    monkeypatch.setenv("OMP_NUM_THREADS", limit)
    before = torch.get_num_threads()
    try:
        assert set_torch_threads(requested) == expected == torch.get_num_threads()
    finally:
        torch.set_num_threads(before)
