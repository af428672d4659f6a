"""Counting the calls that force a device-to-host read, by the module that made them.

On a GPU each such call (``Tensor.item``, a tensor's truth value, ``nonzero``, a boolean mask
index, ...) waits for the device to finish and copies back: one in a step caps the step rate at
the sync latency. On the CPU they cost nothing, but they are the same calls, so they can be
counted here, where no GPU is: :func:`count_host_reads` wraps the reading methods of
``torch.Tensor`` and the reading functions of ``torch`` for the duration of a ``with`` block
and attributes each call to the module of the first calling frame outside ``torch`` itself
(``failsafe_nav.localisation.ekf_slam``, ``torchrl.envs.common``, ...). Inside the block the
CPU-only shortcuts are off (:func:`~failsafe_nav.devices.whole_batch_paths`), so what is counted
is what a GPU step reads.
"""

from __future__ import annotations

import contextlib
import sys
from collections import Counter
from collections.abc import Iterator

import torch

from failsafe_nav.devices import whole_batch_paths
from failsafe_nav.pipeline import make_env

# Tensor methods that always read the tensor's values on the host
READING_METHODS = ("item", "tolist", "cpu", "numpy", "__bool__", "__int__", "__float__", "__index__", "nonzero")
# torch functions that read always (nonzero: the output size) or in a form (where with one argument)
READING_FUNCTIONS = ("nonzero", "masked_select", "unique", "argwhere")


def _caller_module() -> str:
    frame = sys._getframe(2)
    while frame is not None:
        module = frame.f_globals.get("__name__", "")
        if module != __name__ and not (module == "torch" or module.startswith("torch.")):
            return module
        frame = frame.f_back
    return "?"


def _is_mask(index) -> bool:
    if isinstance(index, torch.Tensor):
        return index.dtype == torch.bool
    if isinstance(index, tuple):
        return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in index)
    return False


class HostReads(Counter):
    """Calls per calling module; :meth:`from_package` sums those of one package's modules."""

    def from_package(self, package: str = "failsafe_nav") -> int:
        return sum(n for module, n in self.items() if module == package or module.startswith(package + "."))


@contextlib.contextmanager
def count_host_reads() -> Iterator[HostReads]:
    """Count, inside the block, every call that forces a device-to-host read (see the module
    docstring); yields a :class:`HostReads` that fills as the block runs."""
    counts = HostReads()
    saved_methods = {name: getattr(torch.Tensor, name) for name in READING_METHODS}
    saved_getitem = torch.Tensor.__getitem__
    saved_functions = {name: getattr(torch, name) for name in READING_FUNCTIONS}
    saved_where = torch.where

    def counting(original):
        def wrapper(*args, **kwargs):
            counts[_caller_module()] += 1
            return original(*args, **kwargs)

        return wrapper

    def getitem(self, index):
        if _is_mask(index):
            counts[_caller_module()] += 1
        return saved_getitem(self, index)

    def where(condition, *args, **kwargs):
        if not args and not kwargs:  # the one-argument form is nonzero
            counts[_caller_module()] += 1
        return saved_where(condition, *args, **kwargs)

    try:
        for name, original in saved_methods.items():
            setattr(torch.Tensor, name, counting(original))
        torch.Tensor.__getitem__ = getitem
        for name, original in saved_functions.items():
            setattr(torch, name, counting(original))
        torch.where = where
        with whole_batch_paths():
            yield counts
    finally:
        for name, original in saved_methods.items():
            setattr(torch.Tensor, name, original)
        torch.Tensor.__getitem__ = saved_getitem
        for name, original in saved_functions.items():
            setattr(torch, name, original)
        torch.where = saved_where


def chain_host_reads(cfg, batch: int = 64, steps: int = 20, seed: int = 0) -> HostReads:
    """Host reads over ``steps`` steps of the configured env chain on ``batch`` envs in which no
    env resets (``env.step``, never ``step_and_maybe_reset``; the first step, which builds
    lazily, is not counted), with random actions."""
    from torchrl.envs.utils import step_mdp

    env = make_env(cfg, num_envs=batch, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    actions = env.action_spec_unbatched.n
    td = env.reset()

    def step(td):
        td = td.set("action", torch.randint(0, actions, (batch,), generator=generator))
        return step_mdp(env.step(td))

    td = step(td)
    with count_host_reads() as counts:
        for _ in range(steps):
            td = step(td)
    env.close()
    for module in counts:
        counts[module] /= steps
    return counts
