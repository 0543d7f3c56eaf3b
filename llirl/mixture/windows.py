"""The windowed data the environment models are fitted on (paper, Section III-C).

An environment model maps a window of ``h`` consecutive state-action pairs
``x = [s_1, a_1, ..., s_h, a_h]`` to the matching rewards (``g1``), next states (``g2``) or both
interleaved (``g3``: ``[r_1, s'_1, ..., r_h, s'_h]``). ``gr`` maps what the environment says each
step's reward was computed from (``("next", "reward_input")``, for the locomotion tasks the
step's forward velocity) to the rewards: where the tasks change the reward only, through a
quantity the environment knows (a target velocity), the model needs that quantity and nothing
else. Windows are cut inside episodes only.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey

from llirl.collectors.layout import MASK_KEY, as_episodes, require_keys

ModelKind = Literal["g1", "g2", "g3", "gr"]
MODEL_KINDS: tuple[str, ...] = ("g1", "g2", "g3", "gr")
#: The entries :func:`build_windows` reads (besides the layout's mask or trajectory marks).
WINDOW_KEYS: tuple[NestedKey, ...] = (
    "observation",
    "action",
    ("next", "reward"),
    ("next", "observation"),
)


#: The entry ``gr`` reads its inputs from.
REWARD_INPUT_KEY: NestedKey = ("next", "reward_input")
#: What each model predicts, for messages that list the valid kinds.
MODEL_TARGETS: dict[str, str] = {
    "g1": "reward",
    "g2": "next observation",
    "g3": "both",
    "gr": "reward from the env's reward input",
}


def check_model(kind: str, setting: str = "model") -> str:
    """Returns ``kind``, refused unless it is one of :data:`MODEL_KINDS`.

    Called where a kind is first given (the hook's constructor, the method's setup), so that a
    typo such as ``"g_2"`` fails at once with the setting named, not as a bare ``KeyError`` at
    the first period, once exploration has run.
    """
    if kind not in MODEL_KINDS:
        valid = ", ".join(f"{k!r} ({MODEL_TARGETS[k]})" for k in MODEL_KINDS)
        raise ValueError(f"{setting}={kind!r} is not an environment model; use one of {valid}")
    return kind


def output_dim(kind: str, obs_dim: int) -> int:
    """Width of one step's target: 1 (reward), ``obs_dim`` (next state) or both."""
    check_model(kind, "kind")
    return {"g1": 1, "g2": obs_dim, "g3": 1 + obs_dim, "gr": 1}[kind]


def input_dim(kind: str, obs_dim: int, act_dim: int, reward_input_dim: int = 0) -> int:
    """Width of one step's input: the state-action pair, or for ``gr`` the env's reward input
    (refused when the environment publishes none)."""
    check_model(kind, "kind")
    if kind != "gr":
        return obs_dim + act_dim
    if reward_input_dim < 1:
        raise ValueError(
            "model 'gr' needs an environment that publishes its reward input "
            "(reward_input_dim >= 1, ('next', 'reward_input')); this one does not: use g1"
        )
    return reward_input_dim


def window_keys(kind: str) -> tuple[NestedKey, ...]:
    """The entries :func:`build_windows` reads for ``kind``."""
    return (*WINDOW_KEYS, REWARD_INPUT_KEY) if kind == "gr" else WINDOW_KEYS


def build_windows(
    batch: TensorDictBase,
    kind: str,
    window: int,
    *,
    action_bounds: tuple[float, float] | None = None,
    state_change: bool = True,
    mask_key: NestedKey = MASK_KEY,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Cuts a collected batch into the model's inputs and targets.

    Args:
        batch: a collector batch with ``observation``, ``action``, ``("next", "reward")`` and
            ``("next", "observation")``, in any layout a torchrl collector writes: ``[m, T]``
            with a mask at ``mask_key``, or flat / ``[B, T]`` split on trajectory ids or done
            flags (see :func:`~llirl.collectors.layout.as_episodes`).
        kind: ``"g1"``, ``"g2"``, ``"g3"`` or ``"gr"`` (which also reads
            ``("next", "reward_input")``).
        window: ``h``, the number of consecutive steps in one sample.
        action_bounds: ``(low, high)``: the actions are clipped to these before they enter the
            inputs, so that the models see the action the environment applied (a Gaussian
            policy's raw samples run far outside the box, and the clip is a kink no smooth model
            should have to learn). ``None`` leaves them as recorded.
        state_change: ``g2`` and ``g3`` predict the change of state ``s' - s`` instead of the
            next state ``s'`` (the paper's form): the same information, in units where a change
            of the dynamics is a sizeable fraction of the targets' spread (a next state's
            spread is mostly the state's own), the units of the mixture's ``resolution``.
            Defaults to ``True``.
        mask_key: where a padded batch keeps its mask. Defaults to ``("collector", "mask")``.

    Returns:
        ``(X [N, h * (obs_dim + act_dim)], Y [N, h * output_dim], episode [N])``: one row per
        window whose ``h`` steps all lie inside one episode, and the episode (row) it came from.
    """
    check_model(kind, "kind")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    require_keys(batch, window_keys(kind), "build_windows")
    batch = as_episodes(batch, mask_key=mask_key)
    pairs, target = _inputs_and_targets(batch, kind, action_bounds, state_change)
    mask = batch.get(("collector", "mask"))
    if pairs.shape[1] < window:
        return (
            pairs.new_zeros(0, window * pairs.shape[-1]),
            pairs.new_zeros(0, window * target.shape[-1]),
            torch.zeros(0, dtype=torch.long),
        )

    def cut(x: torch.Tensor) -> torch.Tensor:
        # [m, T, d] -> [m, T - h + 1, h * d], steps in order inside each window
        return x.unfold(1, window, 1).transpose(-1, -2).flatten(-2)

    # A window is valid when its last step is (the mask is a prefix of each row).
    valid = mask[:, window - 1 :]
    rows = torch.arange(pairs.shape[0], device=pairs.device).unsqueeze(-1).expand(valid.shape)
    return cut(pairs)[valid], cut(target)[valid], rows[valid]


def _inputs_and_targets(
    batch: TensorDictBase,
    kind: str,
    action_bounds: tuple[float, float] | None,
    state_change: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each step's model input and target ``([m, T, d_in], [m, T, d_out])`` of a padded batch."""
    reward = batch.get(("next", "reward"))
    if kind == "gr":
        return batch.get(REWARD_INPUT_KEY).to(reward.dtype), reward
    obs, act = batch.get("observation"), batch.get("action")
    if action_bounds is not None:
        act = act.clamp(*action_bounds)
    next_obs = batch.get(("next", "observation"))
    if state_change:
        next_obs = next_obs - obs
    target = {"g1": reward, "g2": next_obs, "g3": torch.cat([reward, next_obs], -1)}[kind]
    return torch.cat([obs, act], -1), target


def exploration_windows(
    draw: Callable[[], TensorDictBase],
    batches: int,
    model: str,
    window: int,
    *,
    action_bounds: tuple[float, float] | None = None,
    state_change: bool = True,
    mask_key: NestedKey = MASK_KEY,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
    """``batches`` exploration batches from ``draw()`` as the mixture's data: ``(X, Y, episode
    of each row, env steps)``, episodes numbered across the batches."""
    xs, ys, eps, steps, offset = [], [], [], 0, 0
    for _ in range(batches):
        batch = draw()
        require_keys(batch, window_keys(model), "the exploration batch")
        episodes = as_episodes(batch, mask_key=mask_key)
        steps += int(episodes.get(MASK_KEY).sum())
        x, y, ep = build_windows(
            episodes, model, window, action_bounds=action_bounds, state_change=state_change
        )
        xs.append(x)
        ys.append(y)
        eps.append(ep + offset)
        offset += episodes.shape[0]
    return torch.cat(xs), torch.cat(ys), torch.cat(eps), steps
