import pytest
import torch
import yaml

from failsafe_nav import load_config
from failsafe_nav.pipeline import make_base_env
from failsafe_nav.sim.maps import FileMap, MapFileError

GENERATORS = ["scatter", "clusters", "perimeter", "corridor", "mixed"]


@pytest.mark.parametrize("name", GENERATORS)
def test_every_start_and_goal_is_valid_over_many_seeds(name):
    cfg = load_config([f"map={name}"])
    env = make_base_env(cfg, num_envs=256, seed=11)
    for seed in range(3):
        env.set_seed(seed)
        td = env.reset()
        start, goal = td["pose"][:, :2], td["goal"]
        lm, mask = env.landmarks, env.landmark_mask
        for point in (start, goal):
            gap = (point[:, None] - lm).norm(dim=-1).masked_fill(~mask, float("inf"))
            assert float(gap.min()) >= cfg.env.start_clearance - 1e-3
            seen = ((gap <= cfg.env.sensor_range - cfg.env.endpoint_visibility_margin) & mask).sum(-1)
            assert int(seen.min()) >= cfg.reward.min_landmarks
            inside = (point >= env.bounds[:, :2]) & (point <= env.bounds[:, 2:])
            assert bool(inside.all())
        assert not td["collision"].any()
        sampled = (env.bounds == torch.tensor([-5.0, -5.0, 35.0, 35.0])).all(-1)  # corridors fix their own
        if sampled.any():
            distance = (goal - start).norm(dim=-1)[sampled]
            assert float(distance.min()) >= cfg.env.min_goal_distance - 1e-4
            assert float(distance.max()) <= cfg.env.max_goal_distance + 1e-4
        counts = mask.sum(-1)
        assert int(counts.min()) >= 2


def test_scatter_counts_vary_within_bounds_and_padding_is_masked():
    cfg = load_config(["map=scatter", "map.min_landmarks=10", "map.max_landmarks=20"])
    env = make_base_env(cfg, num_envs=128, seed=0)
    env.reset()
    counts = env.landmark_mask.sum(-1)
    assert env.landmarks.shape == (128, 20, 2)
    assert 10 <= int(counts.min()) < int(counts.max()) <= 20
    assert float(env.landmarks[~env.landmark_mask].abs().sum()) == 0.0


def test_mixed_draws_every_component():
    cfg = load_config(["map=mixed"])
    env = make_base_env(cfg, num_envs=400, seed=0)
    env.reset()
    # corridors are the only maps whose bounds are not the 30 m square
    square = (env.bounds == torch.tensor([-5.0, -5.0, 35.0, 35.0])).all(-1)
    assert 0.1 < float((~square).float().mean()) < 0.45


def test_file_map_round_trip(tmp_path):
    path = tmp_path / "map.yaml"
    landmarks = [[0.0, 0.0], [4.0, 0.0], [0.0, 4.0], [8.0, 5.0], [12.0, 1.0]]
    path.write_text(yaml.safe_dump({"landmarks": landmarks, "start": [2.0, 2.0, 0.5], "goal": [8.5, 1.5]}))
    cfg = load_config(["map=file", f"map.path={path}", "env.min_goal_distance=1"])
    env = make_base_env(cfg, num_envs=3, seed=0)
    td = env.reset()
    torch.testing.assert_close(env.landmarks[0], torch.tensor(landmarks))
    torch.testing.assert_close(td["pose"], torch.tensor([[2.0, 2.0, 0.5]] * 3))
    torch.testing.assert_close(td["goal"], torch.tensor([[8.5, 1.5]] * 3))
    torch.testing.assert_close(env.bounds[0], torch.tensor([-5.0, -5.0, 17.0, 10.0]))


@pytest.mark.parametrize(
    "content, message",
    [
        ({"start": [0, 0, 0]}, "missing field 'landmarks'"),
        ({"landmarks": []}, "non-empty list"),
        ({"landmarks": [[0, "a"]]}, "finite numbers"),
        ({"landmarks": [[0, float("nan")]]}, "finite numbers"),
        ({"landmarks": [[0, 0, 1]]}, "list of 2 numbers"),
        ({"landmarks": [[0, 0]], "start": [0.5, 0, 0]}, "inside an obstacle"),
        ({"landmarks": [[4, 4]], "goal": [4.3, 4.2]}, r"goal \[4.3, 4.2\] is inside"),  # the file's precision
        ({"landmarks": [[0, 0]], "colour": "red"}, "unknown fields"),
    ],
)
def test_bad_map_files_name_the_file_and_the_problem(tmp_path, content, message):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(content))
    with pytest.raises(MapFileError, match=message) as err:
        FileMap(str(path))
    assert str(path) in str(err.value)


def test_missing_map_file_is_a_clear_error(tmp_path):
    with pytest.raises(MapFileError, match="does not exist"):
        FileMap(str(tmp_path / "nope.yaml"))
