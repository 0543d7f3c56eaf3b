"""Batch layouts: every torchrl collector's output as padded episodes ``[E, T]`` with a mask.

The project's :class:`~llirl.collectors.EpisodeCollector` yields ``[m, T]`` batches of complete
episodes with a ``("collector", "mask")`` of the valid steps. A stock torchrl ``Collector`` yields
its default layout instead: a flat ``[N]`` batch (one env) or ``[B, T]`` (a batched env), the
steps of several trajectories one after another, trajectories told apart by
``("collector", "traj_ids")`` or by ``("next", "done")``. The hooks, losses and model windows of
this package read every layout through :func:`as_episodes`, which leaves a masked batch as it is
(no copy) and splits any other one with torchrl's own
:func:`~torchrl.collectors.utils.split_trajectories`.

A stock collector's batch may begin or end inside an episode. :func:`complete_episodes` says which
rows of the padded layout are whole episodes; :class:`~llirl.trainer.IterationRecorder` carries
the partial ones over to the next batch by trajectory id.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.collectors.utils import split_trajectories

from llirl.errors import MissingKeyError

#: Where the padded layout keeps its mask of valid steps (torchrl's own choice).
MASK_KEY: NestedKey = ("collector", "mask")
#: The trajectory ids torchrl's collectors write.
TRAJ_KEY: NestedKey = ("collector", "traj_ids")
#: The flat position of every step in the batch it came from (see :func:`scatter_back`).
INDEX_KEY: NestedKey = ("collector", "flat_index")


def _key_text(key: NestedKey) -> str:
    return key if isinstance(key, str) else repr(tuple(key))


def require_keys(
    batch: TensorDictBase, keys: Iterable[NestedKey], who: str, *, any_of: bool = False
) -> None:
    """Raises a :class:`~llirl.errors.MissingKeyError` (a ``KeyError``) naming every key of
    ``keys`` that ``batch`` lacks, and ``who``; with ``any_of``, only when it lacks them all,
    saying that one of them suffices."""
    keys = list(keys)
    present = set(batch.keys(include_nested=True, leaves_only=False))
    missing = [k for k in keys if (k if isinstance(k, str) else tuple(k)) not in present]
    refused = len(missing) == len(keys) if any_of else bool(missing)
    if refused:
        names = sorted(_key_text(k) for k in batch.keys(include_nested=True, leaves_only=True))
        raise MissingKeyError(who, [_key_text(k) for k in missing], names, any_of=any_of)


def is_padded(batch: TensorDictBase, mask_key: NestedKey = MASK_KEY) -> bool:
    """Whether ``batch`` already is ``[E, T]`` with a mask at ``mask_key``."""
    key = mask_key if isinstance(mask_key, str) else tuple(mask_key)
    return batch.batch_dims == 2 and key in batch.keys(include_nested=True, leaves_only=True)


def as_episodes(
    batch: TensorDictBase,
    *,
    mask_key: NestedKey = MASK_KEY,
    keep_index: bool = False,
) -> TensorDictBase:
    """``batch`` as padded episodes ``[E, T]`` with the valid steps in ``("collector", "mask")``.

    Args:
        batch: a collected batch: ``[E, T]`` with a mask at ``mask_key`` (returned as it is, the
            mask moved to ``("collector", "mask")`` when it lives elsewhere), or any layout with
            trajectory ids at ``("collector", "traj_ids")`` or ``("next", "done")`` flags, which
            :func:`~torchrl.collectors.utils.split_trajectories` splits.

    Keyword Args:
        mask_key: where a padded batch keeps its mask. Defaults to ``("collector", "mask")``.
        keep_index: also write each step's flat position in ``batch`` at
            ``("collector", "flat_index")``, for :func:`scatter_back`.

    Raises:
        KeyError: when the batch has neither a mask, nor trajectory ids, nor done flags.
        ValueError: for a batch with no dimensions.
    """
    if batch.batch_dims == 0:
        raise ValueError("a collected batch needs at least one batch dimension, got a 0-d one")
    keys = set(batch.keys(include_nested=True, leaves_only=True))
    mask_tuple = mask_key if isinstance(mask_key, str) else tuple(mask_key)
    if is_padded(batch, mask_key):
        if keep_index:
            batch = batch.clone(False)
            batch.set(INDEX_KEY, torch.arange(batch.numel()).reshape(batch.shape))
        if mask_tuple != MASK_KEY:
            batch = batch.clone(False)
            batch.set(MASK_KEY, batch.get(mask_key).to(torch.bool))
        return batch
    if TRAJ_KEY not in keys and ("next", "done") not in keys:
        who = "splitting a batch into episodes"
        require_keys(batch, [TRAJ_KEY, ("next", "done")], who, any_of=True)
    flat = batch.reshape(-1) if batch.batch_dims > 1 else batch
    if keep_index:
        flat = flat.clone(False)
        flat.set(INDEX_KEY, torch.arange(flat.numel()))
    if TRAJ_KEY in keys:
        return split_trajectories(flat, trajectory_key=TRAJ_KEY)
    # No ids: number the trajectories by the done flags along time, batch row by batch row.
    done = batch.get(("next", "done")).reshape(*batch.shape, -1).any(-1)
    if batch.batch_dims == 1:
        done = done.unsqueeze(0)
    ends = torch.cat([done.new_zeros(*done.shape[:-1], 1), done[..., :-1]], -1).long()
    rows = torch.arange(done.shape[0]).unsqueeze(-1) * (done.shape[-1] + 1)
    ids = (ends.cumsum(-1) + rows).reshape(-1)
    flat = flat.clone(False)
    flat.set(TRAJ_KEY, ids)
    return split_trajectories(flat, trajectory_key=TRAJ_KEY)


def complete_episodes(episodes: TensorDictBase) -> torch.Tensor:
    """``[E]``: which rows of a padded batch end with ``done`` on their last valid step."""
    mask = episodes.get(MASK_KEY)
    done = episodes.get(("next", "done")).reshape(*mask.shape, -1).any(-1)
    length = mask.sum(-1)
    last = (length - 1).clamp(min=0).unsqueeze(-1)
    return (length > 0) & done.gather(-1, last).squeeze(-1)


def scatter_back(
    values: torch.Tensor, episodes: TensorDictBase, batch: TensorDictBase
) -> torch.Tensor:
    """Puts per-step ``values [E, T, ...]`` of :func:`as_episodes` (``keep_index=True``) back
    into ``batch``'s own layout, ``[*batch.shape, ...]``."""
    mask = episodes.get(MASK_KEY)
    index = episodes.get(INDEX_KEY)[mask]
    out = values.new_zeros(batch.numel(), *values.shape[2:])
    out[index] = values[mask]
    return out.reshape(*batch.shape, *values.shape[2:])


__all__ = [
    "INDEX_KEY",
    "MASK_KEY",
    "TRAJ_KEY",
    "as_episodes",
    "complete_episodes",
    "is_padded",
    "require_keys",
    "scatter_back",
]
