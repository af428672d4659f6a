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


# the modules holding the longest tests (a sweep killed and rerun, the override fuzz, the SIGINT
# resume, the submitit sweep: 30-100 s each in CI, 2026-12-24), run first
LONGEST_FIRST = ("test_run_lock", "test_override_fuzz", "test_resume", "test_sweep", "test_package", "test_references")


def pytest_collection_modifyitems(config, items):
    """The modules of the longest tests first, each module's tests kept together (its module
    fixtures are built once): the two pytest-xdist workers then end on short tests, not one on a
    minute-long sweep while the other waits."""

    def rank(item) -> int:
        name = item.module.__name__.rsplit(".", 1)[-1]
        return LONGEST_FIRST.index(name) if name in LONGEST_FIRST else len(LONGEST_FIRST)

    items.sort(key=rank)
