import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from failsafe_nav.localisation import EKFSLAMLocaliser
from failsafe_nav.testing.reference import ReferenceEKFSLAM
from failsafe_nav.testing.scenes import LongLoopScene, LoopScene, loop_accuracy, loop_landmarks, ring

DT = 0.25
MEASURED = ("odometry", "landmark_range", "landmark_bearing", "landmark_visible")


def step_both(ekf, refs, measured, t, count_checks=False):
    """One step of the batched filter and of each env's dense reference; they must agree."""
    ekf.update(measured)
    for b, ref in enumerate(refs):
        ref.step(*(measured[k][b].numpy().astype(np.float64 if k != "landmark_visible" else bool) for k in MEASURED))
        n = len(ref.mean)
        if count_checks:
            assert int(ekf.slots_used[b]) == ref.landmarks and int(ekf.dropped[b]) == ref.dropped, f"step {t}"
        np.testing.assert_allclose(ekf.mean[b, :n].numpy(), ref.mean, atol=1e-4, err_msg=f"mean at step {t}")
        np.testing.assert_allclose(ekf.covariance[b, :n, :n].numpy(), ref.cov, atol=1e-4, err_msg=f"step {t}")


def make_ekf(batch, slots, start, **kwargs):
    ekf = EKFSLAMLocaliser(dt=DT, **kwargs)
    ekf.start(torch.arange(batch), start, TensorDict({"landmark_range": torch.zeros(batch, slots)}, [batch]))
    return ekf


@pytest.mark.parametrize("jacobians", ["standard", "first_estimates", "observability_constrained"])
@pytest.mark.parametrize("association", ["known", "nearest"])
def test_matches_the_dense_reference_step_by_step(association, jacobians):
    landmarks = torch.cat([ring(6, 8.5), ring(3, 3.0, phase=0.4)])
    batch = 3
    scene = LoopScene(batch, landmarks, seed=5, turn_every=6)
    kwargs = dict(v_std=0.08, w_std=0.08, range_std=0.1, bearing_std=0.03, association=association, jacobians=jacobians)
    kwargs["position_noise_std"] = 0.01  # the default, which the reference has to be told
    ekf = make_ekf(batch, len(landmarks), scene.pose.clone(), **kwargs)
    refs = [
        ReferenceEKFSLAM(scene.pose[b].double().numpy(), DT, max_landmarks=len(landmarks), **kwargs)
        for b in range(batch)
    ]
    corrected = 0
    for t in range(150):
        measured = scene.step()
        ekf.update(measured)
        for b, ref in enumerate(refs):
            ref.step(
                *(
                    measured[k][b].double().numpy() if k != "landmark_visible" else measured[k][b].numpy()
                    for k in MEASURED
                )
            )
            n = len(ref.mean)
            assert int(ekf.slots_used[b]) == ref.landmarks, f"landmark count at step {t}"
            np.testing.assert_allclose(ekf.mean[b, :n].numpy(), ref.mean, atol=1e-4, err_msg=f"mean at step {t}")
            np.testing.assert_allclose(
                ekf.covariance[b, :n, :n].numpy(), ref.cov, atol=1e-4, err_msg=f"covariance at step {t}"
            )
            assert bool((ekf.covariance[b, n:] == 0).all()) and bool((ekf.mean[b, n:] == 0).all())
        corrected += int(measured["landmark_visible"].any())
    assert corrected > 100 and int(ekf.slots_used.min()) == len(landmarks)


def test_bias_state_and_position_noise_match_the_reference_and_learn_the_bias():
    # a 10% speed bias per robot, told to the filter as a prior of 0.1: the reference matches step
    # by step, and the estimated bias approaches the true one
    landmarks = ring(4, 6.5, phase=0.8)
    batch = 3
    scene = LongLoopScene(batch, landmarks, radius=5.0, seed=11, speed_bias_std=0.1)
    kwargs = dict(v_std=0.05, w_std=0.05, range_std=0.05, bearing_std=0.02, jacobians="observability_constrained")
    extra = dict(odometry_bias_std=0.1, position_noise_std=0.01)
    ekf = make_ekf(batch, len(landmarks), scene.pose.clone(), **kwargs, **extra)
    refs = [
        ReferenceEKFSLAM(scene.pose[b].double().numpy(), DT, max_landmarks=len(landmarks), **kwargs, **extra)
        for b in range(batch)
    ]
    for t in range(200):
        step_both(ekf, refs, scene.step(), t)
    speed_bias = ekf.mean[:, 3].float()
    assert float((speed_bias - scene.speed_bias[:, 0]).abs().max()) < 0.02 < float(scene.speed_bias[:, 0].abs().max())
    means, used = ekf.estimated_landmarks()
    gap = (means[:, :4, None, :] - landmarks[None, None]).norm(dim=-1).min(-1).values  # to the nearest true one
    assert bool(used[:, :4].all()) and float(gap.max()) < 0.5


@pytest.mark.parametrize(
    "association, jacobians",
    [("nearest", "standard"), ("nearest", "observability_constrained"), ("known", "observability_constrained")],
)
def test_gates_match_the_reference_where_they_act(association, jacobians):
    # nearest: pairs of landmarks 0.9 m apart and a filter told a quarter of the motion noise, so
    # ambiguous readings (dropped) and contested landmarks happen; known: 10% false returns, which
    # the outlier gate drops; both implementations agree on every one
    centres = ring(5, 6.0)
    landmarks = torch.cat([centres, centres + torch.tensor([0.9, 0.0])])
    batch = 3
    world = dict(v_std=0.2, w_std=0.2) if association == "nearest" else dict(outlier_rate=0.1)
    scene = LongLoopScene(batch, landmarks, radius=5.0, seed=7, **world)
    kwargs = dict(
        v_std=0.05, w_std=0.05, range_std=0.05, bearing_std=0.02, association=association, jacobians=jacobians
    )
    kwargs["position_noise_std"] = 0.0
    ekf = make_ekf(batch, len(landmarks), scene.pose.clone(), outlier_gate=18.42, **kwargs)
    refs = [
        ReferenceEKFSLAM(scene.pose[b].double().numpy(), DT, max_landmarks=len(landmarks), outlier_gate=18.42, **kwargs)
        for b in range(batch)
    ]
    for t in range(120):
        step_both(ekf, refs, scene.step(), t, count_checks=True)
    assert int(ekf.dropped.sum()) > 0


def test_nearest_association_maps_every_landmark_seen_and_nothing_else():
    landmarks = loop_landmarks()
    scene = LoopScene(4, landmarks, seed=3)
    ekf = make_ekf(4, len(landmarks), scene.pose.clone(), association="nearest", max_landmarks=16)
    seen = torch.zeros(4, len(landmarks), dtype=torch.bool)
    for _ in range(300):
        measured = scene.step()
        seen |= measured["landmark_visible"]
        ekf.update(measured)
    means, used = ekf.estimated_landmarks()
    # every estimate lies within 0.5 m of a landmark that was seen, and every one seen has one; the
    # 99% gate turns away some true matches (more as the map grows overconfident), each a duplicate
    gap = (means[:, :, None, :] - landmarks[None, None]).norm(dim=-1)
    nearest = gap.min(-1)
    for b in range(4):
        assert float(nearest.values[b][used[b]].max()) < 0.5
        assert set(nearest.indices[b][used[b]].tolist()) == set(seen[b].nonzero().flatten().tolist())
        assert int(seen[b].sum()) <= int(ekf.slots_used[b]) <= 2 * int(seen[b].sum())


def test_covariance_stays_symmetric_positive_definite_and_error_small_on_long_loops():
    landmarks = torch.cat([ring(4, 6.0), ring(4, 2.0, phase=math.pi / 4)])
    scene = LoopScene(8, landmarks, seed=2)
    ekf = make_ekf(8, len(landmarks), scene.pose.clone())
    for _ in range(1000):
        ekf.update(scene.step())
    n = ekf.live_size()
    live = ekf.covariance[:, :n, :n]
    assert torch.equal(live, live.transpose(-1, -2))
    assert float(torch.linalg.eigvalsh(live).min()) > 0
    out = ekf.belief(None)
    torch.testing.assert_close(
        out["pose_uncertainty"][:, 0], out["pose_covariance"][:, :2, :2].diagonal(dim1=-2, dim2=-1).sum(-1).sqrt()
    )
    assert float((out["pose_estimate"][:, :2] - scene.pose[:, :2]).norm(dim=-1).max()) < 0.3


@pytest.mark.slow
def test_loop_error_no_worse_than_fastslam1():
    errors = loop_accuracy(batch=32, steps=500, num_particles=100, seed=1)
    assert errors.ekf_slam <= errors.particle_filter, errors


def test_partial_reset_keeps_other_rows_bit_for_bit():
    landmarks = ring(6, 4.0)
    scene = LoopScene(3, landmarks, seed=4, turn_every=6)
    ekf = make_ekf(3, 6, scene.pose.clone())
    for _ in range(30):
        ekf.update(scene.step())
    before = {k: getattr(ekf, k).clone() for k in EKFSLAMLocaliser.RUNTIME_STATE}
    ekf.start(torch.tensor([1]), torch.ones(1, 3), TensorDict({"landmark_range": torch.zeros(3, 6)}, [3]))
    for key, value in before.items():
        assert torch.equal(getattr(ekf, key)[[0, 2]], value[[0, 2]]), key
    assert (
        int(ekf.slots_used[1]) == 0
        and bool((ekf.covariance[1] == 0).all())
        and ekf.mean[1, :3].tolist() == [1.0, 1.0, 1.0]
    )


def test_capacity_limits_the_map_and_ignores_the_rest():
    landmarks = ring(8, 3.0)
    for association in ("known", "nearest"):  # eight in view from the start: nearest confirms them at step 3
        scene = LoopScene(2, landmarks, seed=1, turn_every=6)
        scene.pose[:, :2] = 0.0
        ekf = make_ekf(2, len(landmarks), scene.pose.clone(), association=association, max_landmarks=3)
        for _ in range(20):
            ekf.update(scene.step())
        assert ekf.slots_used.tolist() == [3, 3]
        assert bool(torch.isfinite(ekf.covariance).all())


def test_bad_names_fail_in_one_line():
    with pytest.raises(ValueError, match="association"):
        EKFSLAMLocaliser(association="closest")
    with pytest.raises(ValueError, match="motion_noise_scale"):
        EKFSLAMLocaliser(motion_noise_scale=-1.0)


def test_nees_of_synthetic_gaussian_errors_averages_two_and_flags_a_shrunken_covariance():
    from failsafe_nav.evaluation.localisation import nees_statistics
    from failsafe_nav.localisation.uncertainty import position_nees

    gen = torch.Generator().manual_seed(0)
    n = 20000
    covariance = torch.zeros(n, 3, 3)
    covariance[:, :2, :2] = torch.tensor([[0.04, 0.015], [0.015, 0.02]])
    error = torch.randn(n, 2, generator=gen) @ torch.linalg.cholesky(covariance[0, :2, :2]).T
    truth = torch.zeros(n, 3)
    estimate = torch.cat([error, torch.zeros(n, 1)], -1)
    honest = nees_statistics(position_nees(estimate, truth, covariance))
    assert honest["position_nees_mean"] == pytest.approx(2.0, abs=0.05)
    assert honest["position_nees_median"] == pytest.approx(2 * math.log(2), abs=0.05)
    assert honest["nees_within_95_fraction"] == pytest.approx(0.95, abs=0.005)
    shrunk = nees_statistics(position_nees(estimate, truth, covariance / 10))
    assert shrunk["position_nees_mean"] == pytest.approx(20.0, rel=0.03) and shrunk["nees_within_95_fraction"] < 0.5
    assert nees_statistics(position_nees(estimate, truth, torch.zeros(n, 3, 3))) == {
        "position_nees_mean": None,
        "position_nees_median": None,
        "nees_within_95_fraction": None,
    }


@pytest.mark.parametrize("localiser", ["ground_truth", "dead_reckoning", "particle_filter", "ekf_slam"])
def test_every_localiser_writes_a_symmetric_psd_covariance_consistent_with_its_uncertainty(localiser):
    from failsafe_nav import load_config, make_env

    env = make_env(
        load_config(
            [f"localiser={localiser}", "localiser.num_particles=20"]
            if localiser == "particle_filter"
            else [f"localiser={localiser}"]
        ),
        num_envs=6,
        seed=0,
    )
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(25):
        _, td = env.step_and_maybe_reset(td.set("action", torch.randint(0, 5, (6,), generator=gen)))
        cov, spread = td["pose_covariance"], td["pose_uncertainty"]
        assert cov.shape == (6, 3, 3) and spread.shape == (6, 1)
        torch.testing.assert_close(cov, cov.transpose(-1, -2))
        assert float(torch.linalg.eigvalsh(cov.double()).min()) >= -1e-7
        torch.testing.assert_close(spread[:, 0], (cov[:, 0, 0] + cov[:, 1, 1]).sqrt())
    assert env.observation_spec["pose_covariance"].shape == (6, 3, 3)
    if localiser == "ground_truth":
        assert bool((cov == 0).all())
    else:
        assert float(spread.max()) > 0  # rows reset this step start from the known pose: 0


def test_zero_noise_estimate_equals_truth():
    landmarks = torch.cat([ring(6, 8.0), ring(4, 3.5)])
    scene = LoopScene(2, landmarks, 0.0, 0.0, 0.0, 0.0, turn_every=6)
    ekf = make_ekf(2, len(landmarks), scene.pose.clone(), v_std=0.0, w_std=0.0, range_std=0.0, bearing_std=0.0)
    for _ in range(150):
        measured = scene.step()
        ekf.update(measured)
        torch.testing.assert_close(ekf.outputs(None)["pose_estimate"], scene.pose, atol=1e-4, rtol=0)
    assert bool(torch.isfinite(ekf.covariance).all())


@pytest.mark.parametrize(
    "override, match",
    [
        ("localiser.jacobians=exact", "localiser.jacobians='exact' is not allowed"),
        ("localiser.reanchor_distance=-1", "localiser.reanchor_distance=-1.0 is not allowed"),
        ("localiser.max_landmarks=10", "localiser.max_landmarks=10 is below the 50 landmarks the map can show"),
    ],
)
def test_bad_ekf_slam_options_fail_naming_the_key(override, match):
    from failsafe_nav import load_config
    from failsafe_nav.config import ConfigError

    with pytest.raises(ConfigError, match=match):
        load_config(["localiser=ekf_slam", override])
    assert load_config(["localiser=ekf_slam", "localiser.max_landmarks=50"]).localiser.max_landmarks == 50


def test_an_evaluation_reports_the_map_of_a_nearest_association_ekf():
    from failsafe_nav import load_config, make_env
    from failsafe_nav.evaluation.episodes import evaluate_policy
    from failsafe_nav.testing.scripted import GoalSeekingPolicy

    cfg = load_config(["localiser=ekf_slam", "localiser.association=nearest"])
    env = make_env(cfg, num_envs=12, seed=3)
    summary, records = evaluate_policy(env, GoalSeekingPolicy([-1, -0.5, 0, 0.5, 1], cfg.env.dt), 3, cfg.env.max_steps)
    assert records["map_slots"].shape == (12,) and float(records["map_slots"].sum()) > 20
    assert summary["landmarks_mapped_mean"] >= summary["landmarks_seen_enough_mean"] - 0.1
    assert summary["duplicate_fraction"] <= 0.02 and 0 < summary["landmark_error_mean"] < 0.3


def test_oc_jacobians_see_nothing_along_the_unobservable_directions_and_change_least():
    from failsafe_nav.localisation.ekf_slam.observability import observability_constrained, unobservable_directions
    from failsafe_nav.localisation.range_bearing import observation_model

    gen = torch.Generator().manual_seed(0)
    pose = torch.randn(64, 3, generator=gen, dtype=torch.float64) * 3
    current = pose[:, :2] + torch.randn(64, 2, generator=gen, dtype=torch.float64) * 4
    first = current + torch.randn(64, 2, generator=gen, dtype=torch.float64) * 0.5  # where it was first put
    _, H_pose, H_landmark = observation_model(pose, current)
    oc_pose, oc_landmark = observability_constrained(H_pose, H_landmark, pose, first)
    N = unobservable_directions(pose, first)
    H, oc = torch.cat([H_pose, H_landmark], -1), torch.cat([oc_pose, oc_landmark], -1)
    torch.testing.assert_close(oc @ N, torch.zeros(64, 2, 3, dtype=torch.float64), atol=1e-12, rtol=0)
    # the closest such Jacobian: the general projection H (I - N (N^T N)^-1 N^T)
    projection = torch.eye(5, dtype=torch.float64) - N @ torch.linalg.solve(
        N.transpose(-1, -2) @ N, N.transpose(-1, -2)
    )
    torch.testing.assert_close(oc, H @ projection)
    assert float((oc - H).abs().max()) > 1e-3  # with first != current it does change the Jacobian
    same_pose, same_landmark = observability_constrained(H_pose, H_landmark, pose, current)
    torch.testing.assert_close(torch.cat([same_pose, same_landmark], -1), H)  # at the current estimate: standard


def scan(readings, slots=4):
    """One step standing still that sees ``readings`` {env landmark slot: (range m, bearing rad)}."""
    ranges, bearing, visible = torch.zeros(1, slots), torch.zeros(1, slots), torch.zeros(1, slots, dtype=torch.bool)
    for slot, (r, b) in readings.items():
        ranges[0, slot], bearing[0, slot], visible[0, slot] = r, b, True
    return TensorDict(
        {
            "odometry": torch.zeros(1, 2),
            "landmark_range": ranges,
            "landmark_bearing": bearing,
            "landmark_visible": visible,
        },
        [1],
    )


def test_nearest_association_confirms_a_landmark_at_its_third_sighting_and_forgets_a_lone_false_return():
    ekf = make_ekf(1, 4, torch.zeros(1, 3), association="nearest")  # confirm_sightings=3, tentative_timeout=2 s
    landmark, outlier = (2.0, 0.3), (4.0, -1.2)
    ekf.update(scan({0: landmark, 1: outlier}))  # both enter the state at first sight, tentative
    assert ekf.slots_used.tolist() == [2] and ekf.sightings[0, :2].tolist() == [1, 1]
    assert ekf.estimated_landmarks()[1][0].tolist() == [False, False, False, False]
    ekf.update(scan({0: landmark}))
    ekf.update(scan({0: landmark}))  # its third sighting: confirmed, where the first put it
    means, used = ekf.estimated_landmarks()
    assert used[0].tolist() == [True, False, False, False]
    expected = torch.tensor([2.0 * math.cos(0.3), 2.0 * math.sin(0.3)])
    assert torch.allclose(means[0, 0], expected, atol=1e-5)
    for _ in range(6):  # the false return unseen for 8 steps (2 s): still tentative, still in the state
        ekf.update(scan({0: landmark}))
    assert ekf.sightings[0, 1] == 1 and float(ekf.covariance[0, 5:7, 5:7].abs().sum()) > 0
    ekf.update(scan({0: landmark}))  # 9 steps (2.25 s > 2 s) unseen: marginalised out, its slot free
    assert ekf.sightings[0, :2].tolist() == [3, 0] and ekf.slots_used.tolist() == [2]
    assert float(ekf.mean[0, 5:7].abs().sum()) == 0 and float(ekf.covariance[0, 5:7].abs().sum()) == 0
    assert float(ekf.covariance[0, :, 5:7].abs().sum()) == 0
    ekf.update(scan({0: landmark, 2: (3.0, 1.0)}))  # a new landmark takes the hole
    assert ekf.sightings[0, :3].tolist() == [3, 1, 0] and ekf.slots_used.tolist() == [2]
    assert torch.allclose(ekf.mean[0, 5:7].float(), torch.tensor([3.0 * math.cos(1.0), 3.0 * math.sin(1.0)]), atol=0.05)


def test_confirm_sightings_one_maps_at_first_sight_and_known_association_tracks_no_sightings():
    eager = make_ekf(1, 4, torch.zeros(1, 3), association="nearest", confirm_sightings=1)
    eager.update(scan({0: (2.0, 0.3), 1: (4.0, -1.2)}))
    assert eager.estimated_landmarks()[1][0].tolist() == [True, True, False, False]
    assert eager.sightings.shape == (1, 0)
    known = make_ekf(1, 4, torch.zeros(1, 3), association="known")
    known.update(scan({0: (2.0, 0.3)}))
    assert known.slots_used.tolist() == [1] and known.sightings.shape == (1, 0)


def test_a_tentative_landmark_out_of_range_is_kept_until_the_robot_could_see_it_again():
    # the estimate 4 m away, beyond a 3 m sensor range: its absence is no evidence against it
    ekf = make_ekf(1, 4, torch.zeros(1, 3), association="nearest", sensor_range=3.0)
    ekf.update(scan({0: (2.0, 0.3), 1: (4.0, -1.2)}))
    for _ in range(20):  # 5 s, more than the 2 s timeout
        ekf.update(scan({0: (2.0, 0.3)}))
    assert ekf.sightings[0, :2].tolist() == [3, 1] and int(ekf.unseen[0, 1]) == 0


def test_joseph_update_into_its_own_covariance_gives_the_same_numbers_to_the_bit():
    from failsafe_nav.localisation.ekf_slam.gaussian import joseph_update

    generator = torch.Generator().manual_seed(3)
    batch, n, k2 = 4, 11, 6
    root = torch.randn(batch, n, n, generator=generator, dtype=torch.float64)
    covariance = root @ root.transpose(1, 2) + torch.eye(n, dtype=torch.float64)
    cross = torch.randn(batch, n, k2, generator=generator, dtype=torch.float64)
    S = cross.transpose(1, 2) @ cross + torch.eye(k2, dtype=torch.float64)
    mean, innovation = torch.randn(batch, n, dtype=torch.float64), torch.randn(batch, k2, dtype=torch.float64)
    expected_mean, expected = joseph_update(mean, covariance, innovation, cross, S)
    state = torch.zeros(batch, n + 4, n + 4, dtype=torch.float64)  # a view into a larger state, as in the filter
    state[:, :n, :n] = covariance
    view = state[:, :n, :n]
    got_mean, got = joseph_update(mean, view, innovation, cross, S, out=view)
    assert got.data_ptr() == view.data_ptr()
    assert torch.equal(got_mean.view(torch.int64), expected_mean.view(torch.int64))
    assert torch.equal(view.view(torch.int64), expected.view(torch.int64))  # bitwise: signed zeros too
    assert not torch.equal(expected, covariance) and float(state[:, n:].abs().sum()) == 0.0


@pytest.mark.parametrize("association", ["known", "nearest"])
def test_the_cpu_landmark_addition_of_the_opening_envs_alone_is_the_whole_batch_path_to_the_bit(association):
    """On the CPU ``add_landmarks`` computes only the envs that open a slot; the whole-batch path (a
    GPU's, forced by ``whole_batch_paths``) must leave every buffer the same to the bit, signed
    zeros included, step after step with resets, while the subsets are proper (some envs open a
    slot, others do not)."""
    from failsafe_nav import load_config
    from failsafe_nav.devices import whole_batch_paths
    from failsafe_nav.localisation.base import localiser_of
    from failsafe_nav.pipeline import make_env

    cfg = load_config(["localiser=ekf_slam", f"localiser.association={association}", "map=route_mix"])
    batch = 16
    envs = [make_env(cfg, num_envs=batch, seed=4) for _ in range(2)]
    tds = [env.reset() for env in envs]
    generator = torch.Generator().manual_seed(4)
    proper_subsets = 0
    for t in range(80):
        action = torch.randint(0, envs[0].action_spec_unbatched.n, (batch,), generator=generator)
        used_before = localiser_of(envs[0]).slots_used.clone()
        for i, env in enumerate(envs):
            tds[i].set("action", action.clone())
            if i == 0:
                _, tds[i] = env.step_and_maybe_reset(tds[i])
            else:
                with whole_batch_paths():
                    _, tds[i] = env.step_and_maybe_reset(tds[i])
        fast, whole = localiser_of(envs[0]), localiser_of(envs[1])
        opened = int((fast.slots_used > used_before).sum())
        proper_subsets += 0 < opened < batch
        for name in ("mean", "covariance", "first_map", "slots_used", "slot_of", "sightings"):
            a, b = getattr(fast, name), getattr(whole, name)
            bits = torch.int64 if a.dtype == torch.float64 else a.dtype
            assert torch.equal(a.view(bits), b.view(bits)), f"{name} at step {t}"
        assert torch.equal(tds[0]["observation"], tds[1]["observation"])
    assert proper_subsets >= 5
