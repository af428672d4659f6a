"""Degenerate worlds, non-finite inputs and a 256-env stress run: no crash, no NaN, no leak."""

import math

import pytest
import torch
import yaml
from omegaconf import OmegaConf, open_dict
from tensordict import TensorDictBase

from failsafe_nav import load_config, make_env
from failsafe_nav.localisation.base import raise_if_nonfinite
from failsafe_nav.localisation.finite import NonFiniteInputError
from failsafe_nav.sim.maps.base import MapBatch, MapGenerator
from failsafe_nav.training.trainer import Trainer, check_transitions
from tests.helpers import quiet_overrides

# rules a degenerate world needs: starts may touch obstacles, see nothing, sit on the goal
LOOSE = [
    "env.start_clearance=0",
    "reward.min_landmarks=0",
    "env.min_goal_distance=0",
    "env.endpoint_visibility_margin=0",
]


class EmptyMap(MapGenerator):
    """Worlds without a single landmark (one padded slot, never real)."""

    max_landmarks = 1

    def __init__(self, size: float = 30.0, **_):
        self.size = size

    def generate(self, n, generator, device):
        bounds = torch.tensor([0.0, 0.0, self.size, self.size], device=device).expand(n, 4).clone()
        return MapBatch.without_endpoints(
            torch.zeros(n, 1, 2, device=device), torch.zeros(n, 1, dtype=torch.bool, device=device), bounds
        )


def map_file(tmp_path, name: str, **content) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(content))
    return str(path)


def assert_all_finite(td: TensorDictBase) -> None:
    for key, value in td.items(include_nested=True, leaves_only=True):
        if value.is_floating_point():
            assert torch.isfinite(value).all(), key


def rollout(cfg, steps: int = 40, num_envs: int = 6) -> TensorDictBase:
    env = make_env(cfg, num_envs=num_envs, seed=0)
    # the random actions come from torch's global generator: seeded, so that the rollout does not
    # depend on what the tests before it drew (a CI order once left 1 episode ending at its first step, not 4)
    torch.manual_seed(0)
    td = env.rollout(steps, break_when_any_done=False)  # random actions, done rows reset
    assert_all_finite(td)
    return td


@pytest.mark.parametrize("localiser", ["particle_filter", "dead_reckoning"])
def test_a_world_without_landmarks(localiser):
    cfg = load_config([f"localiser={localiser}", "map=scatter", "map._target_=tests.test_degenerate.EmptyMap", *LOOSE])
    td = rollout(cfg)
    assert not td["next", "landmark_visible"].any()
    assert (td["next", "observation"][..., :36] == 1).all()  # every range bin empty


def test_every_landmark_out_of_range(tmp_path):
    path = map_file(
        tmp_path,
        "far",
        landmarks=[[50.0, 50.0], [52.0, 50.0]],
        start=[0.0, 0.0, 0.0],
        goal=[6.0, 0.0],
        bounds=[-10.0, -10.0, 60.0, 60.0],
    )
    td = rollout(load_config(["localiser=particle_filter", "map=file", f"map.path={path}", *LOOSE]))
    assert not td["next", "landmark_visible"].any()
    assert (td["next", "effective_sample_size"] > 0).all()


def test_start_next_to_an_obstacle_collides_cleanly(tmp_path):
    path = map_file(tmp_path, "tight", landmarks=[[1.1, 0.0], [0.0, 3.0]], start=[0.0, 0.0, 0.0], goal=[-6.0, 0.0])
    cfg = load_config(
        ["localiser=particle_filter", "map=file", f"map.path={path}", *LOOSE, "env.angular_velocities=[0.0]"]
    )
    td = rollout(cfg, steps=8)
    assert td["next", "collision"][:, 0].all()  # straight ahead: hits the disc on the first step
    assert td["next", "terminated"][:, 0].all()


def test_goal_at_the_start_ends_every_episode_on_its_first_step(tmp_path):
    path = map_file(tmp_path, "here", landmarks=[[3.0, 0.0], [0.0, 3.0]], start=[0.0, 0.0, 0.0], goal=[0.0, 0.0])
    td = rollout(load_config(["localiser=particle_filter", "map=file", f"map.path={path}", *LOOSE]), steps=20)
    assert td["next", "done"].all() and td["next", "success"].all()
    assert (td["next", "step_count"] == 1).all()


def test_envs_of_a_batch_end_on_their_first_step_while_the_others_run(tmp_path):
    here = map_file(tmp_path, "here", landmarks=[[3.0, 0.0], [0.0, 3.0]], start=[0.0, 0.0, 0.0], goal=[0.0, 0.0])
    away = map_file(
        tmp_path, "away", landmarks=[[3.0, 3.0], [-3.0, 3.0], [3.0, -3.0]], start=[0.0, 0.0, 0.0], goal=[8.0, 0.0]
    )
    cfg = load_config(["localiser=particle_filter", *LOOSE])
    with open_dict(cfg):  # each row draws one of the two worlds
        cfg.map = OmegaConf.create(
            {
                "_target_": "failsafe_nav.sim.maps.MixedMap",
                "weights": {"here": 1.0, "away": 3.0},
                "components": {
                    name: {"_target_": "failsafe_nav.sim.maps.FileMap", "path": path}
                    for name, path in (("here", here), ("away", away))
                },
            }
        )
    td = rollout(cfg, steps=40, num_envs=8)
    done, steps = td["next", "done"].squeeze(-1), td["next", "step_count"].squeeze(-1)
    assert (done & (steps == 1)).sum() >= 3  # episodes in the goal-at-start world end at once
    assert (steps > 5).any()  # while other rows keep going
    assert (done.any(0) & ~done.all(0)).any()


def test_a_huge_world_far_from_the_origin(tmp_path):
    offset = 1.0e4
    landmarks = [[offset + x, offset + y] for x, y in [(3, 0), (0, 3), (-3, 0), (0, -3), (6, 2), (9, -2)]]
    path = map_file(tmp_path, "far_away", landmarks=landmarks, start=[offset, offset, 0.0], goal=[offset + 10, offset])
    td = rollout(load_config(["localiser=particle_filter", "map=file", f"map.path={path}", *LOOSE]))
    error = torch.linalg.vector_norm(td["next", "pose_estimate"][..., :2] - td["next", "pose"][..., :2], dim=-1)
    assert error.max() < 2.0


def test_nan_in_measurements_or_odometry_is_caught_at_the_localiser(cfg):
    env = make_env(load_config(["localiser=particle_filter"]), num_envs=4, seed=0)
    td = env.reset()
    sense = env.base_env._observation

    def broken_sensor(rows, odometry):  # row 2 reads NaN ranges
        out = sense(rows, odometry)
        out["landmark_range"][2] = math.nan
        return out

    env.base_env._observation = broken_sensor
    localiser = env.transform[0]
    env.step(td.set("action", torch.zeros(4, dtype=torch.long)))  # recorded on the device, not read back
    with pytest.raises(NonFiniteInputError, match=r"'landmark_range' holds NaN or Inf in env row\(s\) \[2\]"):
        localiser.raise_if_nonfinite()
    localiser.raise_if_nonfinite()  # reported once
    bad = td.clone().set("odometry", torch.tensor([[1.0, 0.0], [math.inf, 0.0], [1.0, 0.0], [1.0, 0.0]]))
    localiser._step(td, bad)
    with pytest.raises(NonFiniteInputError, match=r"'odometry' .* \[1\]"):
        raise_if_nonfinite(env)
    # a reset (which reads anyway) reports what it finds first
    env.base_env._observation = sense
    localiser._step(td, bad)
    with pytest.raises(NonFiniteInputError, match=r"'odometry' .* \[1\]"):
        env.reset()


def test_non_finite_transitions_never_reach_the_replay_buffer(cfg):
    env = make_env(cfg, num_envs=2, seed=0)
    data = env.rollout(3).reshape(-1)
    check_transitions(data)
    data["next", "reward"][1] = math.nan
    with pytest.raises(FloatingPointError, match="refusing to store"):
        check_transitions(data)


@pytest.mark.slow
def test_stress_256_envs_with_partial_terminations_no_nan_no_filter_leak(tmp_path):
    cfg = load_config(
        quiet_overrides(
            tmp_path,
            "localiser=particle_filter",
            "localiser.num_particles=16",
            "env.num_envs=256",
            "train.frames_per_batch=1024",
            "train.total_frames=6144",
            "agent.init_random_frames=3072",
            "train.checkpoint_every_frames=0",
            "agent.buffer_size=8192",
            "recorder=none",
            "env.max_steps=30",
        )
    )
    trainer = Trainer(cfg, tmp_path)
    localiser = trainer.env.transform[0]
    initialise = localiser.initialise
    resets = []

    def checked_initialise(rows, start_pose, tensordict):
        initialise(rows, start_pose, tensordict)
        # a reset row starts from scratch: all particles at the start, equal weights, empty map
        assert torch.equal(localiser.poses[rows], start_pose[:, None].expand(-1, localiser.num_particles, 3))
        assert torch.allclose(localiser.log_weights[rows], torch.tensor(-math.log(localiser.num_particles)))
        assert (
            (localiser.landmarks[rows] == 0).all()
            and (localiser.slot_of[rows] == -1).all()
            and (localiser.slots_used[rows] == 0).all()
        )
        resets.append(len(rows))

    localiser.initialise = checked_initialise
    trainer.train()
    assert trainer.frames == 6144 and trainer.episodes > 100
    partial = [n for n in resets[1:] if n < 256]
    assert len(partial) > 10  # many resets of some rows while the others kept going
    size = len(trainer.agent.buffer)
    stored = trainer.agent.buffer.storage[:size]
    assert (
        size == 6144 and torch.isfinite(stored["observation"]).all() and torch.isfinite(stored["next", "reward"]).all()
    )


def test_a_covariance_that_turns_non_finite_is_caught_naming_key_and_rows():
    env = make_env(load_config(["localiser=ekf_slam"]), num_envs=4, seed=0)
    td = env.reset()
    env.transform[0].covariance[3, 0, 0] = math.inf  # as if the filter's arithmetic had overflowed
    env.step(td.set("action", torch.zeros(4, dtype=torch.long)))
    with pytest.raises(
        NonFiniteInputError, match=r"'pose_covariance' holds NaN or Inf in env row\(s\) \[3\]; the localiser's own"
    ):
        raise_if_nonfinite(env)


def test_a_nan_during_training_is_named_before_its_batch_reaches_the_buffer(tmp_path):
    cfg = load_config(
        quiet_overrides(
            tmp_path,
            "localiser=ekf_slam",
            "env.num_envs=4",
            "train.frames_per_batch=64",
            "train.total_frames=256",
            "agent.init_random_frames=64",
            "train.checkpoint_every_frames=0",
            "agent.buffer_size=512",
            "recorder=none",
        )
    )
    trainer = Trainer(cfg, tmp_path)
    sense, calls = trainer.env.base_env._observation, []

    def failing_sensor(rows, odometry):  # from the 20th step on (the second batch), row 1 reads Inf
        out = sense(rows, odometry)
        if len(out["landmark_range"]) == 4:  # a step of every env, not a partial reset
            calls.append(1)
            if len(calls) >= 20:
                out["landmark_range"][1] = math.inf
        return out

    trainer.env.base_env._observation = failing_sensor
    with pytest.raises(NonFiniteInputError, match=r"'landmark_range' holds NaN or Inf in env row\(s\) \[1\]"):
        trainer.train()
    stored = trainer.agent.buffer.storage[: len(trainer.agent.buffer)]
    assert len(trainer.agent.buffer) == 64 and bool(torch.isfinite(stored["observation"]).all())
