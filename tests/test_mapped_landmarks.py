"""env.observe_map: the localiser's own map beyond the sensor, binned as the scan, from beliefs only."""

import math

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from failsafe_nav import load_config, make_env
from failsafe_nav.agents.dqn import DQNAgent
from failsafe_nav.localisation.base import Localiser
from failsafe_nav.training.snapshot import env_state, load_env_state
from failsafe_nav.transforms.binning import env_observation_size
from failsafe_nav.transforms.mapped_landmarks import MappedLandmarkBinning, map_observation

PLAIN = 74  # the paper's state: 36 + 36 + 2


def test_map_observation_bins_the_landmarks_beyond_the_sensor_by_bearing_in_the_believed_frame():
    # four bins of 90 degrees: [-pi, -pi/2), [-pi/2, 0), [0, pi/2), [pi/2, pi)
    means = torch.tensor([[[10.0, 0.0], [0.0, 8.0], [0.0, 12.0], [3.0, 0.0], [-12.0, 0.0]]])
    known = torch.tensor([[True, True, True, True, False]])
    spread = torch.tensor([[0.2, 0.5, 0.3, 0.1, 0.05]])
    facing_east = map_observation(means, known, spread, torch.tensor([[0.0, 0.0, 0.0]]), 4, 5.0, 20.0, 1.0)
    nearest, count, spreads = facing_east[0, :4], facing_east[0, 4:8], facing_east[0, 8:]
    # (10, 0) dead ahead falls in bin 2, (0, 8) and (0, 12) at +90 degrees in bin 3; (3, 0) is inside
    # the sensor's 5 m (the scan shows it) and (-12, 0) is not in the map
    assert nearest.tolist() == pytest.approx([1.0, 1.0, 0.5, 0.4])
    assert count.tolist() == [0.0, 0.0, 1.0, 2.0]
    assert spreads.tolist() == pytest.approx([1.0, 1.0, 0.2, 0.3])  # the smallest spread of the bin
    # facing north from (0, -1): (10, 0) is now to the right (-84 degrees, bin 1)
    facing_north = map_observation(means, known, spread, torch.tensor([[0.0, -1.0, math.pi / 2]]), 4, 5.0, 20.0, 1.0)
    assert facing_north[0, 4:8].tolist() == [0.0, 1.0, 2.0, 0.0]
    assert facing_north[0, 1].item() == pytest.approx(math.hypot(10.0, 1.0) / 20.0)
    # distances past map_range and spreads past spread_scale clip to 1
    far = map_observation(means * 3, known, spread * 10, torch.zeros(1, 3), 4, 5.0, 20.0, 1.0)
    assert far[0, 3].item() == 1.0 and far[0, 11].item() == 1.0 and far[0, 7].item() == 2.0  # (0, 24), (0, 36)
    assert far[0, 2].item() == pytest.approx(9.0 / 20.0)  # (3, 0) x 3 is now beyond the sensor


def rollout_with_actions(env, steps, seed=0):
    generator = torch.Generator().manual_seed(seed)
    td = env.reset()
    observations = []
    for _ in range(steps):
        action = torch.randint(0, 5, (env.batch_size[0],), generator=generator)
        td = env.step_and_maybe_reset(td.set("action", action))[1]
        observations.append(td["observation"].clone())
    return torch.stack(observations), td


def test_under_ekf_slam_the_appended_entries_are_the_filters_map_and_the_scan_part_is_unchanged():
    overrides = ["localiser=ekf_slam", "map=route_mix"]
    with_map = make_env(load_config([*overrides, "env.observe_map=true"]), num_envs=6, seed=4)
    plain = make_env(load_config(overrides), num_envs=6, seed=4)
    check_env_specs(make_env(load_config([*overrides, "env.observe_map=true"]), num_envs=2))
    observed, td = rollout_with_actions(with_map, 40)
    unmapped, _ = rollout_with_actions(plain, 40)
    assert observed.shape == (40, 6, PLAIN + 3 * 36)
    assert torch.equal(observed[..., :PLAIN], unmapped)  # the option draws nothing and changes nothing else
    localiser = next(t for t in with_map.transform if isinstance(t, Localiser))
    mapping = next(t for t in with_map.transform if isinstance(t, MappedLandmarkBinning))
    assert mapping.localiser is localiser and not list(mapping.children())  # read, not owned
    copied = mapping.clone()  # a clone leaves the chain: it looks its localiser up again where it lands
    assert copied.parent is None and copied.localiser is None
    means, known = localiser.estimated_landmarks()
    spread = localiser.estimated_landmark_spread()
    expected = map_observation(means, known, spread, td["pose_estimate"], 36, 5.0, 20.0, 1.0)
    assert torch.equal(observed[-1, :, PLAIN:], expected)
    assert float(observed[-1, :, PLAIN + 36 : PLAIN + 72].sum()) > 0  # 40 steps at 1 m/s map landmarks beyond 5 m
    # the filter's spread is the largest eigenvalue's square root of each landmark's 2 x 2 block
    start = localiser.map_start
    row, slot = known.nonzero()[0].tolist()
    block = localiser.covariance[row, start + 2 * slot : start + 2 * slot + 2, start + 2 * slot : start + 2 * slot + 2]
    assert spread[row, slot].item() == pytest.approx(torch.linalg.eigvalsh(block.double())[-1].sqrt().item(), rel=1e-5)


def test_under_the_particle_filter_the_map_is_the_most_likely_particles():
    env = make_env(load_config(["localiser=particle_filter", "env.observe_map=true"]), num_envs=3, seed=2)
    observed, td = rollout_with_actions(env, 30)
    localiser = next(t for t in env.transform if isinstance(t, Localiser))
    means, known = localiser.estimated_landmarks()
    best = localiser.log_weights.argmax(-1)
    covariance = localiser.landmarks[torch.arange(3), best, :-1, 2:]
    row, slot = known.nonzero()[0].tolist()
    a, b, c = covariance[row, slot].tolist()
    block = torch.tensor([[a, b], [b, c]], dtype=torch.float64)
    assert localiser.estimated_landmark_spread()[row, slot].item() == pytest.approx(
        torch.linalg.eigvalsh(block)[-1].sqrt().item(), rel=1e-5
    )
    expected = map_observation(
        means, known, localiser.estimated_landmark_spread(), td["pose_estimate"], 36, 5.0, 20.0, 1.0
    )
    assert torch.equal(observed[-1, :, PLAIN:], expected)


def test_without_a_localiser_map_the_sightings_are_averaged_per_episode_and_cleared_at_its_reset():
    env = make_env(load_config(["localiser=ground_truth", "env.observe_map=true", "map=route_mix"]), num_envs=4, seed=1)
    td = env.reset()
    mapping = next(t for t in env.transform if isinstance(t, MappedLandmarkBinning))
    assert mapping.localiser is None
    ever_seen = td["landmark_visible"].clone()
    for _ in range(30):
        td = env.step(td.set("action", torch.full((4,), 2)))["next"]
        ever_seen |= td["landmark_visible"]
    # the pose is the truth, so the averaged sightings sit on the true landmarks within the range noise
    means = mapping.sighting_sum / mapping.sighting_count.clamp_min(1)[..., None]
    assert torch.equal(mapping.sighting_count > 0, ever_seen)
    error = (means - env.base_env.landmarks[:, : means.shape[1]]).norm(dim=-1)[ever_seen]
    assert float(error.max()) < 0.3 and int(ever_seen.sum()) > 8
    assert float(mapping.sighting_spread.abs().max()) == 0.0  # the true pose has no spread
    flags = torch.tensor([True, False, False, False])[:, None]
    out = env.reset(td.set("_reset", flags))
    assert torch.equal(mapping.sighting_count[0] > 0, out["landmark_visible"][0])  # only the new episode's scan
    assert torch.equal(mapping.sighting_count[1:] > 0, ever_seen[1:])


def test_the_sightings_map_resumes_exactly_from_the_env_state():
    env = make_env(load_config(["localiser=dead_reckoning", "env.observe_map=true"]), num_envs=3, seed=5)
    td = env.reset()
    for _ in range(10):
        td = env.step_and_maybe_reset(td.set("action", torch.full((3,), 3)))[1]
    saved, saved_td = env_state(env), td.clone()

    def continue_for(td):
        for _ in range(10):
            td = env.step_and_maybe_reset(td.set("action", torch.full((3,), 1)))[1]
        return td["observation"].clone()

    first = continue_for(td)
    load_env_state(env, saved)
    assert torch.equal(continue_for(saved_td), first)
    assert float(first[:, PLAIN:].sum()) != 0.0


def test_the_agent_and_its_replay_memory_are_sized_for_the_longer_observation():
    cfg = load_config(["localiser=ekf_slam", "env.observe_map=true"])
    assert (
        env_observation_size(cfg.env)
        == PLAIN + 108
        == make_env(cfg, num_envs=1).observation_spec["observation"].shape[-1]
    )
    ((_, plain_bytes, _),) = DQNAgent.memory_parts(load_config(["localiser=ekf_slam"]))
    ((_, mapped_bytes, _),) = DQNAgent.memory_parts(cfg)
    assert mapped_bytes - plain_bytes == cfg.agent.buffer_size * 2 * 4 * 108
