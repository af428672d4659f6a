import os

# before torch is imported: the two pytest-xdist workers, and the trainings they start in
# subprocesses, take one thread each (pipeline.set_torch_threads caps train.num_threads by it)
os.environ["OMP_NUM_THREADS"] = "1"

import pytest  # noqa: E402
import torch  # noqa: E402

from failsafe_nav import load_config  # noqa: E402


@pytest.fixture(autouse=True)
def _single_thread():
    torch.set_num_threads(1)


@pytest.fixture
def cfg():
    return load_config()
