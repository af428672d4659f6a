"""Progress on a terminal, nothing in a log file: the training bar, the evaluation's and the console logs."""

import io
import logging

import pytest

from failsafe_nav import load_config
from failsafe_nav.evaluation import evaluate_policy
from failsafe_nav.pipeline import make_env
from failsafe_nav.reporting.printout import RolloutProgress
from failsafe_nav.training.logs import PLAIN_FORMAT, plain_console_logs
from failsafe_nav.training.trainer import Trainer
from tests.helpers import quiet_overrides


class Terminal(io.StringIO):
    """A stream that says it is a terminal, as a shell's stderr does."""

    def isatty(self) -> bool:
        return True


class Straight:
    def __call__(self, td):
        td["action"] = td["observation"].new_full((td.batch_size[0],), 2).long()
        return td


@pytest.mark.parametrize(
    "stream, enabled, shown", [(Terminal, True, True), (io.StringIO, True, False), (Terminal, False, False)]
)
def test_the_evaluation_bar_counts_every_ended_episode_on_a_terminal_only(monkeypatch, stream, enabled, shown):
    err = stream()
    monkeypatch.setattr("sys.stderr", err)
    cfg = load_config(["recorder=none", "env.max_steps=40"])
    env = make_env(cfg, num_envs=6, seed=1)
    progress = RolloutProgress("held-out episodes", enabled)
    evaluate_policy(env, Straight(), 1, 40, observers=[progress])
    if shown:
        assert progress.bar.n == progress.bar.total == 6  # every episode counted as it ended
    text = err.getvalue()
    assert ("held-out episodes" in text and "/6" in text) == shown
    assert shown or text == ""


@pytest.mark.slow  # two short trainings
def test_the_training_bar_ends_at_the_frames_it_trains_and_stays_out_of_a_log_file(tmp_path, monkeypatch):
    # 1,000 frames in batches of 256: it trains 1,024, and the bar's total says so
    overrides = quiet_overrides(tmp_path, "train.total_frames=1000", "train.progress_bar=true", "recorder=none")
    overrides = [o for o in overrides if not o.startswith("train.checkpoint_every")]
    err = Terminal()
    monkeypatch.setattr("sys.stderr", err)
    Trainer(load_config(overrides), tmp_path / "terminal").train()
    shown = err.getvalue()
    assert "/1024 [" in shown and "/1000 [" not in shown
    log_file = io.StringIO()
    monkeypatch.setattr("sys.stderr", log_file)
    Trainer(load_config(overrides), tmp_path / "file").train()
    assert "\r" not in log_file.getvalue() and "frame/s" not in log_file.getvalue()


def test_torchrls_console_lines_have_no_colour_codes_in_a_file():
    logger = logging.getLogger("torchrl")
    into_file, into_terminal = io.StringIO(), Terminal()
    handlers = [logging.StreamHandler(into_file), logging.StreamHandler(into_terminal)]
    coloured = logging.Formatter("\033[92m%(message)s\033[0m")
    for handler in handlers:
        handler.setFormatter(coloured)
        logger.addHandler(handler)
    try:
        assert plain_console_logs() >= 1
        logger.warning("a collector message")
    finally:
        for handler in handlers:
            logger.removeHandler(handler)
    assert "\033" not in into_file.getvalue() and "a collector message" in into_file.getvalue()
    assert "\033[92m" in into_terminal.getvalue()  # a terminal keeps TorchRL's colours
    assert handlers[0].formatter._fmt == PLAIN_FORMAT
