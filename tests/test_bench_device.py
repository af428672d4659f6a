"""The device command: its smoke run end to end on the CPU, and its refusals."""

import pytest
import torch

from failsafe_nav.arguments import ConfigError
from failsafe_nav.tools.bench import main as bench
from failsafe_nav.tools.bench_device import CHAINS, check_fits, config


@pytest.mark.slow  # about 20 s: a whole bench run
def test_the_device_command_runs_end_to_end_on_the_cpu_at_a_smoke_size(capsys):
    result = bench(["--device", "cpu", "--smoke"])
    checks = result["self_check"]
    assert checks["ekf_slam"]["max_estimate_gap_vs_cpu"] == 0.0  # the same device: the same numbers
    assert checks["ground_truth_host_reads_per_step"] == 0 and checks["ekf_slam_host_reads_per_step"] == 1
    assert [(row["chain"], row["B"]) for row in result["rows"]] == [(name, 8) for name in CHAINS]
    for row in result["rows"]:
        assert row["env"] > 0 and row["policy"] > 0 and row["training"] > 0
    printed = capsys.readouterr().out
    assert "| chain | # envs | env steps/s | + policy inference steps/s | + training frames/s |" in printed


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_without_the_device_it_says_what_is_missing_in_one_line_and_exits_2(capsys):
    with pytest.raises(SystemExit) as stop:
        bench(["--device", "cuda"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no CUDA device is visible" in err


def test_a_batch_too_large_for_the_device_is_refused_with_its_estimate():
    cfg = config(CHAINS["fastslam2_P100"], torch.device("cpu"))
    need = check_fits(cfg, 16384, torch.device("cpu"), free=1e15)
    assert need > 1e9  # 16384 envs x 100 particles x 41 slots: gigabytes
    with pytest.raises(ConfigError, match=r"B=16384 with localiser=ParticleFilterLocaliser needs about .* GB"):
        check_fits(cfg, 16384, torch.device("cpu"), free=need / 2)
