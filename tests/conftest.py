import pytest
import torch

from failsafe_nav import load_config


@pytest.fixture(autouse=True)
def _single_thread():
    torch.set_num_threads(1)


@pytest.fixture
def cfg():
    return load_config()
