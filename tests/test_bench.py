"""The benchmark's paired chain-over-bare figure (issue 19's ratio), at a toy size."""

import pytest

from failsafe_nav.tools.bench import action_mask_figures, chain_over_bare


@pytest.mark.parametrize("resets", [False, True])
def test_chain_over_bare_measures_both_and_reports_their_ratio(cfg, resets):
    figures = chain_over_bare(cfg, batch=8, steps=3, resets=resets, rounds=1)
    assert figures["chain_steps_per_s"] > 0 and figures["bare_steps_per_s"] > 0
    assert figures["ratio"] == figures["chain_steps_per_s"] / figures["bare_steps_per_s"]


def test_the_mask_figure_times_the_cut_and_the_whole_scan_on_route_maps_and_leaves_the_cut_in_place():
    from failsafe_nav.transforms import action_mask

    kept = action_mask.in_view
    figures = action_mask_figures(quick=True, batch=8)
    assert figures["in_view_ms_B8"] > 0 and figures["every_slot_ms_B8"] > 0
    assert figures["speed_up"] == figures["every_slot_ms_B8"] / figures["in_view_ms_B8"]
    assert figures["slots"] == 50 and 0 < figures["slots_in_view_mean"] < 50  # route_mix's slots, a few seen
    assert action_mask.in_view is kept


# the main job at a toy size: the mechanism, not the figures
TOY_MAIN_JOB = [
    "env.num_envs=8",
    "train.frames_per_batch=256",
    "agent.updates_per_batch=8",
    "agent.init_random_frames=512",
    "agent.hidden_sizes=[16]",
    "agent.batch_size=16",
    "agent.buffer_size=4096",
    "train.validation_episodes=4",
    "train.num_threads=1",
    "eval.episodes=4",
]


@pytest.mark.slow
def test_the_training_group_measures_two_revisions_alternately_and_checks_seeds_on_held_out_episodes():
    import subprocess

    from failsafe_nav.tools.training_rate import held_out_success, repository_root, side_by_side

    figures = side_by_side("HEAD", 2048, rounds=1, overrides=TOY_MAIN_JOB)
    assert [len(runs) for runs in figures["runs"].values()] == [1, 1]
    for (rate,) in figures["runs"].values():  # main_job_rate in a fresh interpreter at each revision
        assert (rate["frames"], rate["num_envs"], rate["updates_per_batch"]) == (2048, 8, 8)
        shares = [rate[f"share_{part}"] for part in ("env", "learner", "validation")]
        assert all(0 < share < 1 for share in shares) and sum(shares) == pytest.approx(1)
        assert rate["seconds_for_400k_frames"] == pytest.approx(400_000 / rate["frames_per_s"])
    medians = figures["median_frames_per_s"]
    assert figures["speed_up"] == medians["this checkout"] / medians["HEAD"]
    ((ours,), (theirs,)) = figures["runs"]["this checkout"], figures["runs"]["HEAD"]
    assert figures["speed_up_per_round"] == [ours["frames_per_s"] / theirs["frames_per_s"]]
    assert figures["median_speed_up_per_round"] == figures["speed_up_per_round"][0]
    listed = subprocess.run(["git", "-C", str(repository_root()), "worktree", "list"], capture_output=True, text=True)
    assert "previous" not in listed.stdout
    check = held_out_success([0, 1], frames=1024, overrides=TOY_MAIN_JOB)
    assert set(check["seeds"]) == {0, 1}
    stops = [run["at_its_stop"] for run in check["seeds"].values()]
    assert check["at_its_stop"]["mean"] == pytest.approx(sum(stops) / 2)
    assert check["at_its_stop"]["committed_mean_std"] == (50.3, 3.5)
