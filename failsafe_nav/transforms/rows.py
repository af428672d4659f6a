"""Running a row-wise transform on the rows a partial reset starts anew, not the whole batch."""

from __future__ import annotations

from tensordict import TensorDict, TensorDictBase
from torchrl.envs.transforms import Transform

from failsafe_nav.sim.env import reset_rows


def call_on_reset_rows(transform: Transform, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
    """``transform._call`` on the rows being reset, zeros in ``out_keys`` elsewhere.

    After ``_reset`` TorchRL's ``EnvBase.reset`` keeps the previous step's values in every row
    the ``_reset`` mask leaves alone (it merges by the mask), so at B = 1024 with a few resets per
    step, computing those rows is most of a transform's reset cost, thrown away. The call's
    inputs (``in_keys``, and ``optional_in_keys`` where present) are gathered for the reset rows
    only; the transform must be row-wise (each output row a function of the same input row).
    Worth it only where the call costs more than the gathering (the binning at B >= 256)."""
    batch = tensordict_reset.batch_size[0]
    rows = reset_rows(tensordict, batch)
    if rows is None or len(rows) == batch:
        return transform._call(tensordict_reset)
    keys = [
        *transform.in_keys,
        *(k for k in getattr(transform, "optional_in_keys", ()) if k in tensordict_reset.keys()),
    ]
    inputs = {key: tensordict_reset.get(key)[rows] for key in keys}
    part = transform._call(TensorDict(inputs, batch_size=[len(rows)], device=tensordict_reset.device))
    for key in transform.out_keys:
        value = part.get(key)
        tensordict_reset.set(key, value.new_zeros((batch, *value.shape[1:])).index_copy_(0, rows, value))
    return tensordict_reset
