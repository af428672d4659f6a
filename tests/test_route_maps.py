"""Route-choice map families: start and goal free, the straight line blind for its open stretch,
and the intended route keeping landmarks in view where the scene says one exists."""

import pytest
import torch

from failsafe_nav.config import ConfigError, load_config
from failsafe_nav.sim.maps import InletMap, IslandsMap, StraitMap
from failsafe_nav.sim.maps.polyline import points_at, segment_lengths
from failsafe_nav.sim.start_goal import EndpointRules, sample_endpoints

FAMILIES = {"strait": StraitMap, "inlet": InletMap, "islands": IslandsMap}
SENSOR_RANGE = 5.0


def _distances(points, scene):
    return torch.cdist(points, scene.landmarks).masked_fill(~scene.mask[:, None], float("inf"))


@pytest.mark.parametrize("name", FAMILIES)
def test_family_invariants_over_many_scenes(name):
    generator = FAMILIES[name]()
    scene = generator.scenes(1000, torch.Generator().manual_seed(7), "cpu")
    # the straight line: its blind stretch is at least the scene's open length
    line = torch.linspace(0, 1, 400)[None, :, None] * scene.goal[:, None, :]
    blind = (_distances(line, scene).amin(-1) > SENSOR_RANGE).float().mean(1) * scene.goal.norm(dim=-1)
    assert (blind >= scene.open_length - 0.1).all()
    assert scene.open_length.min() >= generator.min_open and scene.open_length.max() <= generator.max_open
    # both kinds of scene occur
    assert 0.3 < scene.has_route.float().mean() < 0.75
    # the intended route: free of obstacles (1 m discs), landmarks in view, shorter than the bound
    length = segment_lengths(scene.route).sum(1)
    assert length.max() <= generator.longest_route() + 1e-4
    points, _ = points_at(scene.route, torch.linspace(0, 1, 300)[None] * length[:, None])
    distance = _distances(points, scene)[scene.has_route]
    assert distance.amin() > 1.5
    seen = (distance <= SENSOR_RANGE).sum(-1)
    assert seen.min() >= (0 if name == "islands" else 1)
    assert (seen >= 2).float().mean() > (0.99 if name == "islands" else 0.998)


@pytest.mark.parametrize("name", FAMILIES)
def test_start_and_goal_pass_the_endpoint_rules(name):
    maps = FAMILIES[name]().generate(1000, torch.Generator().manual_seed(3), "cpu")
    assert maps.has_start.all() and maps.has_goal.all()
    start, goal, ok = sample_endpoints(maps, EndpointRules(), torch.Generator().manual_seed(0))
    assert ok.float().mean() > 0.97  # the env draws a new map for the rest
    torch.testing.assert_close(start[:, :2], maps.start[:, :2])
    torch.testing.assert_close(goal, maps.goal)
    inside = (maps.start[:, :2] > maps.bounds[:, :2] + 2).all(-1) & (maps.start[:, :2] < maps.bounds[:, 2:] - 2).all(-1)
    assert inside.all()


def test_without_a_route_the_chain_and_the_head_are_gone():
    strait = StraitMap(detour_probability=0.0).scenes(200, torch.Generator().manual_seed(1), "cpu")
    assert not strait.has_route.any() and strait.mask.sum(1).max() <= 10  # two shores only
    inlet = InletMap(head_probability=0.0).scenes(200, torch.Generator().manual_seed(1), "cpu")
    # every point across the head is out of range of some wall: a blind crossing at any height
    head = InletMap(head_probability=1.0).scenes(200, torch.Generator().manual_seed(1), "cpu")
    assert (inlet.mask.sum(1) < head.mask.sum(1)).all()
    islands = IslandsMap(gap_probability=1.0).scenes(200, torch.Generator().manual_seed(1), "cpu")
    full = IslandsMap(gap_probability=0.0).scenes(200, torch.Generator().manual_seed(1), "cpu")
    assert (full.mask.sum(1) - islands.mask.sum(1) == 3).all()  # one island of three missing


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["map=strait", "map.min_open=-1"], "map.min_open=-1.0 is not allowed"),
        (["map=strait", "map.max_open=40"], "map: its longest intended route is 56.0 m"),
        (["map=inlet", "map.min_depth=3", "map.max_depth=4"], "map.min_depth=3.0 must be at least"),
        (["map=islands", "map.min_offset=4"], "map.min_offset=4.0 must be at least"),
        (["map=strait", "map.min_shore_landmarks=0"], "map.min_shore_landmarks=0 is not allowed"),
        (["map=route_mix", "env.max_steps=80"], "map.components.strait: its longest intended route"),
        (["map=strait", "map.max_landmarks=12"], "map.max_landmarks=12 leaves 2 chain slots"),
    ],
)
def test_bad_generator_parameters_fail_in_one_line_naming_the_key(overrides, match):
    with pytest.raises(ConfigError, match=match) as err:
        load_config(overrides)
    assert "\n" not in str(err.value)


def test_route_mix_trains_on_the_new_families_and_leaves_islands_out():
    cfg = load_config(["map=route_mix"])
    assert set(cfg.map.components) == {"scatter", "clusters", "perimeter", "corridor", "strait", "inlet"}
    assert cfg.map.weights.strait == 2.0
