"""What a user sees when a command goes wrong: one message naming the problem, no traceback."""

import pytest

from tests.helpers import run_cli

pytestmark = pytest.mark.slow  # trainings, subprocesses or sweeps: the slow tier


@pytest.mark.parametrize(
    "override, expected",
    [
        ("env.dt=-0.5", "config error: env.dt=-0.5 is not allowed: expected a number > 0"),
        (
            "localiser=particle_filter localiser.num_particles=0",
            "config error: localiser.num_particles=0 is not allowed: expected an integer >= 1",
        ),
        ("env.dtt=0.1", "Key 'dtt' not in 'EnvConfig'"),
        ("localiser=kalman", "Could not find 'localiser/kalman'"),
        ("map=file", "map.path is empty"),
        ("map=file map.path=/no/such/map.yaml", "map file error: map file /no/such/map.yaml does not exist"),
        ("hydra.run.dir=/dev/null/run", "config error: output dir /dev/null/run is not writable"),
        ("resume=/no/such/run", "config error: resume=/no/such/run: checkpoint /no/such/run does not exist"),
    ],
)
def test_bad_input_fails_fast_with_one_clear_message(tmp_path, override, expected):
    args = override.split()
    if not override.startswith("hydra.run.dir"):
        args.append(f"hydra.run.dir={tmp_path / 'run'}")
    result = run_cli("failsafe_nav.train", *args)
    assert result.returncode != 0
    assert expected in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()  # a failed start leaves no dir behind
