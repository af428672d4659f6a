import pytest
import torch

from failsafe_nav import load_config


@pytest.fixture(autouse=True)
def _single_thread():
    torch.set_num_threads(1)


@pytest.fixture
def cfg():
    return load_config()


def quiet_overrides(tmp_path, *extra):
    """Overrides for tiny training runs that write into ``tmp_path``."""
    return [
        "train.total_frames=2048",
        "train.frames_per_batch=256",
        "train.init_random_frames=512",
        "train.eval_episodes=8",
        "train.eval_every_frames=0",
        "train.checkpoint_every_frames=1024",
        "train.progress_bar=false",
        "train.log_every_batches=2",
        "env.num_envs=8",
        "agent.hidden_sizes=[32,32]",
        "agent.buffer_size=4096",
        "agent.batch_size=32",
        "eval.episodes=8",
        "eval.trace_episodes=2",
        "recorder.episodes=2",
        *extra,
    ]
