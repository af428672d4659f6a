import numpy as np
import pytest
import torch
from tensordict import TensorDict

from failsafe_nav.localisation import ParticleFilterLocaliser
from failsafe_nav.localisation import fastslam as fs
from failsafe_nav.sim.kinematics import unicycle_step
from failsafe_nav.testing.reference import ReferenceFastSLAM
from failsafe_nav.testing.scenes import LoopScene, loop_accuracy, ring

DT = 0.25


def make_filter(batch, particles, slots, start, **kwargs):
    pf = ParticleFilterLocaliser(num_particles=particles, dt=DT, **kwargs)
    td = TensorDict({"pose": start, "landmark_range": torch.zeros(batch, slots)}, [batch])
    pf.start(torch.arange(batch), start, td)
    return pf


def test_zero_noise_estimate_equals_truth():
    landmarks = torch.cat([ring(6, 8.0), ring(4, 3.5)])
    scene = LoopScene(2, landmarks, 0.0, 0.0, 0.0, 0.0, turn_every=6)
    pf = make_filter(2, 50, len(landmarks), scene.pose.clone(), v_std=0.0, w_std=0.0, range_std=1e-3, bearing_std=1e-4)
    for _ in range(150):
        measured = scene.step()
        pf.update(measured)
        estimate = pf.outputs(measured)["pose_estimate"]
        torch.testing.assert_close(estimate, scene.pose, atol=1e-3, rtol=0)


@pytest.mark.slow
def test_loop_among_landmarks_beats_dead_reckoning_fivefold():
    errors = loop_accuracy(batch=32, steps=500, num_particles=100, seed=1)
    assert errors.particle_filter < 0.3, errors
    assert errors.dead_reckoning > 5 * errors.particle_filter, errors
    assert errors.fastslam2 < 0.3 and errors.dead_reckoning > 5 * errors.fastslam2, errors


def test_open_space_no_update_uncertainty_grows_and_estimate_follows_dead_reckoning():
    start = torch.tensor([[0.0, 0.0, 0.0]])
    pf = make_filter(1, 2000, 4, start, seed=0)
    weights = pf.log_weights.clone()
    dead = start.clone()
    spreads = []
    for t in range(60):
        command = torch.tensor([[1.0, 1.0 if t % 4 == 0 else 0.0]])
        pf.update(
            TensorDict(
                {
                    "odometry": command,
                    "landmark_range": torch.zeros(1, 4),
                    "landmark_bearing": torch.zeros(1, 4),
                    "landmark_visible": torch.zeros(1, 4, dtype=torch.bool),
                },
                [1],
            )
        )
        dead = unicycle_step(dead, command[:, 0], command[:, 1], DT)
        out = pf.belief(None)
        spreads.append(float(out["pose_uncertainty"]))
        assert torch.equal(pf.log_weights, weights)
        assert float(out["effective_sample_size"]) == pytest.approx(2000, rel=1e-4)
    assert spreads[-1] > 3 * spreads[9] > 0
    assert all(b >= a * 0.98 for a, b in zip(spreads, spreads[1:]))
    assert float((out["pose_estimate"][:, :2] - dead[:, :2]).norm()) < 0.1


def test_systematic_resampling_counts_within_one_of_n_w():
    torch.manual_seed(0)
    logits = torch.randn(16, 50) * 2
    log_w = fs.normalise_log_weights(logits)
    positions = fs.resampling_positions("systematic", torch.rand(16, 50))
    ancestors = fs.resample_indices(log_w, positions)
    counts = torch.zeros(16, 50).scatter_add_(1, ancestors, torch.ones(16, 50))
    expected = 50 * log_w.exp()
    assert bool(((counts - expected).abs() < 1 + 1e-4).all())


def test_resampled_particles_own_independent_maps():
    start = torch.zeros(1, 3)
    pf = make_filter(1, 8, 3, start, resample_threshold=1.0)
    pf.landmark_means[0, 3, 0] = torch.tensor([5.0, 5.0])
    pf.landmark_covariances[0, 3, 0] = torch.tensor([0.1, 0.0, 0.1])
    pf.slot_of[0, 0], pf.slots_used[0] = 0, 1  # env slot 0 lives in map slot 0
    pf.log_weights = fs.normalise_log_weights(torch.tensor([[-50.0] * 3 + [0.0] + [-50.0] * 4]))
    pf.resample(torch.full((1, 8), 0.5))
    assert bool((pf.landmark_means[0, :, 0] == torch.tensor([5.0, 5.0])).all())  # all descend from particle 3
    pf.landmark_means[0, 0, 0, 0] = -1.0
    pf.landmark_covariances[0, 0, 0, 0] = 7.0
    assert float(pf.landmark_means[0, 1, 0, 0]) == 5.0 and float(pf.landmark_covariances[0, 1, 0, 0]) == pytest.approx(
        0.1
    )
    assert pf.landmark_seen[0].all(0)[0] and not pf.landmark_seen[0, :, 1:].any()


@pytest.mark.parametrize("dense", [pytest.param(True, marks=pytest.mark.slow), False])
def test_long_runs_stay_finite(dense):
    landmarks = ring(12, 6.0) if dense else ring(12, 60.0)
    scene = LoopScene(4, landmarks, seed=2, turn_every=6)
    scene.pose[:, :2] = 0.0  # circle round the middle of the ring
    pf = make_filter(4, 30, len(landmarks), scene.pose.clone(), seed=1)
    for _ in range(2000):
        measured = scene.step()
        pf.update(measured)
    out = pf.belief(None)
    for tensor in (pf.poses, pf.log_weights, pf.landmarks, *out.values()):
        assert bool(torch.isfinite(tensor).all())


def test_degenerate_landmark_at_zero_range_and_underflowing_weights():
    start = torch.zeros(2, 3)
    pf = make_filter(2, 20, 2, start, seed=0)
    zero = TensorDict(
        {
            "odometry": torch.zeros(2, 2),
            "landmark_range": torch.zeros(2, 2),
            "landmark_bearing": torch.zeros(2, 2),
            "landmark_visible": torch.ones(2, 2, dtype=torch.bool),
        },
        [2],
    )
    for _ in range(3):
        pf.update(zero)
    pf.log_weights = torch.full((2, 20), -1e30)
    pf.log_weights = fs.normalise_log_weights(pf.log_weights - 1e30)
    assert bool(torch.isfinite(pf.log_weights).all())
    far = zero.clone().set("landmark_range", torch.full((2, 2), 1e4))  # wildly inconsistent: likelihoods underflow
    pf.update(far)
    for value in pf.outputs(None).values():
        assert bool(torch.isfinite(value).all())


def test_partial_reset_keeps_other_rows_bit_for_bit():
    landmarks = ring(6, 4.0)
    scene = LoopScene(3, landmarks, seed=4, turn_every=6)
    pf = make_filter(3, 20, 6, scene.pose.clone(), seed=2)
    for _ in range(30):
        measured = scene.step()
        pf.update(measured)
    before = {k: getattr(pf, k).clone() for k in ("poses", "log_weights", "landmarks", "slot_of", "slots_used")}
    td = TensorDict({"pose": torch.zeros(3, 3), "landmark_range": torch.zeros(3, 6)}, [3])
    pf.start(torch.tensor([1]), torch.zeros(1, 3), td)
    for key, value in before.items():
        assert torch.equal(getattr(pf, key)[[0, 2]], value[[0, 2]]), key
    assert not pf.landmark_seen[1].any() and bool((pf.poses[1] == 0).all()) and int(pf.slots_used[1]) == 0


@pytest.mark.parametrize(
    "proposal,association,resampling",
    [
        pytest.param("fastslam1", "known", "systematic", marks=pytest.mark.slow),
        pytest.param("fastslam1", "known", "stratified", marks=pytest.mark.slow),
        pytest.param("fastslam1", "nearest", "systematic", marks=pytest.mark.slow),
        pytest.param("fastslam1", "nearest", "stratified", marks=pytest.mark.slow),
        pytest.param("fastslam2", "known", "systematic", marks=pytest.mark.slow),
        ("fastslam2", "nearest", "stratified"),
    ],
)
def test_matches_the_per_particle_reference_step_by_step(proposal, association, resampling):
    landmarks = torch.cat([ring(6, 8.5), ring(3, 3.0, phase=0.4)])
    batch, particles = 2, 12
    scene = LoopScene(batch, landmarks, seed=5, turn_every=6)
    kwargs = dict(
        v_std=0.08,
        w_std=0.08,
        range_std=0.1,
        bearing_std=0.03,
        resampling=resampling,
        association=association,
        proposal=proposal,
    )
    pf = make_filter(batch, particles, len(landmarks), scene.pose.clone(), motion_noise_scale=1.0, **kwargs)
    refs = [
        ReferenceFastSLAM(scene.pose[b].double().numpy(), particles, DT, max_landmarks=len(landmarks), **kwargs)
        for b in range(batch)
    ]
    gen = torch.Generator().manual_seed(9)
    resampled = 0
    for t in range(120):
        measured = scene.step()
        command, scan_range, scan_bearing, scan_visible = (
            measured[k] for k in ("odometry", "landmark_range", "landmark_bearing", "landmark_visible")
        )
        noise, uniforms = torch.randn(batch, particles, 2, generator=gen), torch.rand(batch, particles, generator=gen)
        pf.step(command, scan_range, scan_bearing, scan_visible, noise, uniforms)
        for b, ref in enumerate(refs):
            ref.step(
                command[b].double().numpy(),
                scan_range[b].double().numpy(),
                scan_bearing[b].double().numpy(),
                scan_visible[b].numpy(),
                noise[b].double().numpy(),
                uniforms[b].double().numpy(),
            )
            poses = np.array([p.pose for p in ref.particles])
            np.testing.assert_allclose(pf.poses[b].numpy(), poses, atol=1e-4, err_msg=f"poses at step {t}")
            np.testing.assert_allclose(
                pf.log_weights[b].exp().numpy(), ref.weights(), atol=1e-4, err_msg=f"weights at step {t}"
            )
            out = pf.belief(None)
            np.testing.assert_allclose(out["pose_estimate"][b].numpy(), ref.estimate(), atol=1e-4)
            np.testing.assert_allclose(out["pose_covariance"][b].numpy(), ref.covariance(), atol=1e-5, rtol=1e-4)

            def map_slot(slot, b=b):
                return int(pf.slot_of[b, slot]) if association == "known" else slot

            for i, particle in enumerate(ref.particles):
                assert {map_slot(j) for j in particle.landmarks} == set(
                    pf.landmark_seen[b, i, :-1].nonzero().flatten().tolist()
                )
                for slot, (mean, cov) in particle.landmarks.items():
                    np.testing.assert_allclose(pf.landmark_means[b, i, map_slot(slot)].numpy(), mean, atol=1e-4)
                    a, c_b, c = pf.landmark_covariances[b, i, map_slot(slot)].tolist()
                    np.testing.assert_allclose([[a, c_b], [c_b, c]], cov, atol=1e-4)
        resampled += int(all(abs(w - 1 / particles) < 1e-6 for w in refs[0].weights()))
    assert resampled > 3  # resampling was exercised


@pytest.mark.slow
def test_compiled_update_matches_eager():
    landmarks = torch.cat([ring(6, 8.5), ring(3, 3.0, phase=0.4)])
    eager_scene, compiled_scene = (
        LoopScene(4, landmarks, seed=6, turn_every=6),
        LoopScene(4, landmarks, seed=6, turn_every=6),
    )
    eager = make_filter(4, 16, len(landmarks), eager_scene.pose.clone(), seed=1)
    compiled = make_filter(4, 16, len(landmarks), compiled_scene.pose.clone(), seed=1, compile=True)
    for _ in range(40):
        eager.update(eager_scene.step())
        compiled.update(compiled_scene.step())
    assert compiled._compiled is not None  # it compiled here rather than falling back
    torch.testing.assert_close(compiled.poses, eager.poses, atol=1e-4, rtol=0)
    torch.testing.assert_close(compiled.landmarks, eager.landmarks, atol=1e-4, rtol=1e-4)


def test_seeded_evaluation_under_the_filter_repeats_exactly():
    from failsafe_nav import load_config, make_env
    from failsafe_nav.evaluation import run_episodes
    from failsafe_nav.testing.scripted import GoalSeekingPolicy

    cfg = load_config(["localiser=particle_filter", "localiser.num_particles=20"])
    env = make_env(cfg, num_envs=6)
    policy = GoalSeekingPolicy(cfg.env.angular_velocities, cfg.env.dt)
    first = run_episodes(env, policy, seed=3, max_steps=60)
    run_episodes(env, policy, seed=4, max_steps=60)  # consumes the filter's random stream
    again = run_episodes(env, policy, seed=3, max_steps=60)
    for key, value in first.items():
        torch.testing.assert_close(value, again[key], rtol=0, atol=0, equal_nan=True, msg=key)
    assert float(first["position_error_mean"].mean()) > 0


@pytest.mark.parametrize("proposal", ["fastslam1", "fastslam2"])
def test_the_sync_free_resampling_path_gives_the_same_filter(proposal):
    # the GPU path (masked ancestors for every env, no count read back) against the CPU path
    # (only the resampling rows), on the same scene and draws: bit for bit
    landmarks = ring(8, 5.0)
    scenes = [LoopScene(6, landmarks, seed=9, turn_every=6) for _ in range(2)]
    filters = [
        make_filter(6, 40, len(landmarks), scenes[0].pose.clone(), seed=3, proposal=proposal, sync_free=flag)
        for flag in (True, False)
    ]
    resampled = 0
    for _ in range(60):
        for scene, pf in zip(scenes, filters):
            pf.update(scene.step())
        resampled += int((filters[1].log_weights == filters[1].log_weights[:, :1]).all(-1).sum())
        for key in ("poses", "log_weights", "landmarks"):
            assert torch.equal(getattr(filters[0], key), getattr(filters[1], key)), key
    assert resampled > 0


@pytest.mark.parametrize("proposal", ["fastslam1", "fastslam2"])
def test_nearest_association_opens_a_landmark_only_beyond_the_outer_gate(proposal):
    # one landmark at 2 m, then a reading of it 0.4 m long (squared distance about 8 in range alone:
    # a match), 0.6 m long (about 18: between the 99% and 99.99% gates, ambiguous: unused) and
    # 1.0 m long (about 50: a new landmark); motion noise too small to matter
    kwargs = dict(association="nearest", range_std=0.1, bearing_std=0.01, v_std=1e-6, w_std=1e-6, proposal=proposal)
    for extra, opens in ((0.6, False), (1.0, True)):
        pf = make_filter(1, 8, 4, torch.zeros(1, 3), **kwargs)
        for r in (2.0, 2.0 + extra):
            pf.update(
                TensorDict(
                    {
                        "odometry": torch.zeros(1, 2),
                        "landmark_range": torch.tensor([[r, 0.0, 0.0, 0.0]]),
                        "landmark_bearing": torch.zeros(1, 4),
                        "landmark_visible": torch.tensor([[True, False, False, False]]),
                    },
                    [1],
                )
            )
        assert pf.landmark_seen[0, :, :-1].sum(-1).tolist() == [1 + opens] * 8, (extra, proposal)


def test_nearest_association_confirms_at_the_third_sighting_and_forgets_a_lone_false_return():
    pf = make_filter(1, 8, 4, torch.zeros(1, 3), association="nearest", v_std=1e-6, w_std=1e-6)

    def scan(readings):
        ranges, bearing, visible = torch.zeros(1, 4), torch.zeros(1, 4), torch.zeros(1, 4, dtype=torch.bool)
        for slot, (r, b) in readings.items():
            ranges[0, slot], bearing[0, slot], visible[0, slot] = r, b, True
        keys = ("landmark_range", "landmark_bearing", "landmark_visible")
        return TensorDict({"odometry": torch.zeros(1, 2), **dict(zip(keys, (ranges, bearing, visible)))}, [1])

    landmark, outlier = (2.0, 0.3), (4.0, -1.2)
    pf.update(scan({0: landmark, 1: outlier}))  # both known to every particle, both tentative
    assert pf.landmark_seen[0, :, :2].all() and not pf.estimated_landmarks()[1].any()
    pf.update(scan({0: landmark}))
    pf.update(scan({0: landmark}))  # the third sighting: in the map
    assert pf.estimated_landmarks()[1][0].tolist() == [True, False, False, False]
    for _ in range(6):  # 9 steps unseen within range after its one sighting (2.25 s > 2 s): forgotten
        pf.update(scan({0: landmark}))
    assert pf.landmark_seen[0, :, 1].all()
    pf.update(scan({0: landmark}))
    assert not pf.landmark_seen[0, :, 1].any() and pf.landmark_seen[0, :, 0].all()
    pf.update(scan({0: landmark, 2: (3.0, 1.0)}))  # a new landmark takes the hole
    assert pf.landmark_seen[0, :, 1].all() and pf.sightings[0, :, 1].tolist() == [1] * 8
