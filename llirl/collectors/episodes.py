"""``EpisodeCollector``: one batch = one batched rollout of ``m`` complete episodes.

The lifelong protocol counts in iterations of exactly ``m`` episodes, not in frames, so the
collector runs every row of the batched environment from a reset until it terminates or hits the
time limit, and yields the usual torchrl layout: a ``[m, T]`` tensordict with ``("next", ...)``
entries and a ``("collector", "mask")`` of the valid steps (``T`` <= the horizon; the rollout stops
once every row is done). Rows that finished early are zero-padded and masked.

On a :class:`~llirl.envs.BatchedTaskEnv` whose transforms act only at reset (``TaskSchedule``), the
inner loop calls the policy's ``sample`` and the environment's ``advance`` on plain tensors and
builds the tensordict once per rollout. This keeps torchrl's interfaces (a ``BaseCollector``, the
standard keys) while skipping the per-step tensordict, spec and transform machinery, which is most
of the cost of a rollout on environments this small. Any other environment is rolled out through
its own ``rollout``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import BaseCollector
from torchrl.envs import EnvBase, TransformedEnv

from llirl.collectors.layout import as_episodes
from llirl.envs.batched import REWARD_INPUT, BatchedTaskEnv
from llirl.policies.gaussian import GaussianMLPActor
from llirl.transforms.task_schedule import TaskSchedule


def _reset_only(env: EnvBase) -> BatchedTaskEnv | None:
    """The base env when it is batched and every transform acts at reset only, else ``None``."""
    if isinstance(env, BatchedTaskEnv):
        return env
    if isinstance(env, TransformedEnv) and isinstance(env.base_env, BatchedTaskEnv):
        transforms = list(env.transform) if hasattr(env.transform, "__iter__") else [env.transform]
        if all(isinstance(t, TaskSchedule) for t in transforms):
            return env.base_env
    return None


def _horizon(env: EnvBase) -> int | None:
    """The time limit of one of the project's envs (possibly transformed), else ``None``."""
    base = env.base_env if isinstance(env, TransformedEnv) else env
    return base.horizon if isinstance(base, BatchedTaskEnv) else None


class EpisodeCollector(BaseCollector):
    """Yields batches of complete episodes, one row of the environment per episode.

    Args:
        env: a batched environment, ``batch_size=[m]`` (one of the project's, or any torchrl
            env such as ``SerialEnv`` / ``ParallelEnv``, rolled out through its ``rollout``), or
            an unbatched one (``batch_size=[]``), which gives one episode per batch.
        policy: a module reading ``"observation"`` and writing ``"action"``. When it has a
            ``sample(observation) -> (action, log_prob)`` method, the fast path uses it. A policy
            with ``history = k > 1`` gets the window of the last ``k`` observations instead
            (``[m, k, obs_dim]``, the first observation repeated at an episode's start), and
            the batch holds the windows as ``"observation_history"``.

    Keyword Args:
        total_batches: how many batches the iterator yields; ``None`` for no end.
        max_steps: the rollout length cap. Defaults to the environment's ``horizon``; needed
            for other environments.
    """

    def __init__(
        self,
        env: EnvBase,
        policy: Any,
        *,
        total_batches: int | None = None,
        max_steps: int | None = None,
    ) -> None:
        super().__init__()
        if len(env.batch_size) > 1 or env.batch_size.numel() < 1:
            raise ValueError(
                "EpisodeCollector runs one episode per row of a 1-D batched env (or one per "
                f"batch on an unbatched env), got batch_size {list(env.batch_size)}"
            )
        self.unbatched = len(env.batch_size) == 0
        self.env = env
        self.policy = policy
        self._fast_env = _reset_only(env)
        horizon = None if max_steps is not None else _horizon(env)
        self.max_steps = int(max_steps if max_steps is not None else horizon or 0)
        if self.max_steps < 1:
            raise ValueError(
                f"max_steps must be given for a {type(env).__name__}: it has no horizon"
            )
        self.total_batches = total_batches
        self.num_rows = 1 if self.unbatched else int(env.batch_size[0])
        self.total_frames = (
            -1 if total_batches is None else int(total_batches) * self.num_rows * self.max_steps
        )
        self.frames_per_batch = self.num_rows * self.max_steps
        self.requested_frames_per_batch = self.frames_per_batch
        self.init_random_frames = 0
        self.frames = 0
        self.batches = 0
        self.history = int(getattr(policy, "history", 1))
        if self.history > 1 and self._fast_env is None:
            raise ValueError(
                "a policy over observation windows needs a BatchedTaskEnv with reset-only "
                "transforms"
            )

    # ------------------------------------------------------------------------------ rollouts
    def _sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        sample = getattr(self.policy, "sample", None)
        if sample is not None:
            return sample(observation)
        td = TensorDict({"observation": observation}, batch_size=observation.shape[:1])
        td = self.policy(td)
        return td.get("action"), td.get("action_log_prob", None)

    @torch.no_grad()
    def rollout(self) -> TensorDictBase:
        """Runs one batch of episodes and returns it as a ``[m, T]`` tensordict.

        A policy with state of its own across steps (a waypoint explorer) is told that a batch
        begins: ``policy.begin_rollout(rows, device)`` when it has that method."""
        begin = getattr(self.policy, "begin_rollout", None)
        if callable(begin):
            begin(self.num_rows, self.env.device or "cpu")
        data = self._fast_rollout() if self._fast_env is not None else self._env_rollout()
        valid = data.get(("collector", "mask"))
        m = self.num_rows
        data.set(
            ("collector", "traj_ids"),
            (torch.arange(m) + self.batches * m).unsqueeze(-1).expand(valid.shape).clone(),
        )
        self.frames += int(valid.sum())
        self.batches += 1
        return data

    def _drawer(self) -> Any:
        """The policy when it draws as :class:`GaussianMLPActor` does (``draw`` and
        ``noise_log_prob``, ``sample`` not overridden), whose log-densities are then computed
        once per rollout; else ``None``."""
        policy = self.policy
        if isinstance(policy, GaussianMLPActor) and type(policy).sample is GaussianMLPActor.sample:
            return policy
        return None

    def _fast_rollout(self) -> TensorDictBase:
        env = self._fast_env
        assert env is not None
        drawer = self._drawer() if self.history == 1 else None
        obs = self.env.reset().get("observation")
        alive = torch.ones(self.num_rows, dtype=torch.bool, device=obs.device)
        steps: list[tuple[Any, ...]] = []
        windows: list[torch.Tensor] = []
        reward_inputs: list[torch.Tensor] = []
        window = obs.unsqueeze(1).expand(-1, self.history, -1) if self.history > 1 else None
        for _ in range(self.max_steps):
            if window is not None:
                windows.append(window)
                action, log_prob = self._sample(window)
            elif drawer is not None:  # its noise now, the log-density once at the end
                action, log_prob = drawer.draw(obs)
            else:
                action, log_prob = self._sample(obs)
            next_obs, reward, terminated, truncated = env.advance(action)
            steps.append((obs, action, log_prob, next_obs, reward, terminated, truncated, alive))
            published = env.reward_input() if env.reward_input_dim else None
            if published is not None:
                reward_inputs.append(published)
            obs = next_obs
            if window is not None:
                window = torch.cat([window[:, 1:], next_obs.unsqueeze(1)], dim=1)
            alive = alive & ~(terminated | truncated)
            if not bool(alive.any()):
                break
        cols = list(zip(*steps, strict=True))
        mask = torch.stack(cols[7], 1)
        terminated = torch.stack(cols[5], 1) & mask
        truncated = torch.stack(cols[6], 1) & mask
        if len(steps) == self.max_steps:
            truncated[:, -1] |= mask[:, -1] & ~terminated[:, -1]
        done = terminated | truncated
        reward = torch.stack(cols[4], 1) * mask
        after: dict[str, torch.Tensor] = {
            "observation": torch.stack(cols[3], 1),
            "reward": reward.unsqueeze(-1),
            "done": done.unsqueeze(-1),
            "terminated": terminated.unsqueeze(-1),
            "truncated": truncated.unsqueeze(-1),
        }
        if reward_inputs:
            after[REWARD_INPUT] = torch.stack(reward_inputs, 1)
        out: dict[str, Any] = {
            "observation": torch.stack(cols[0], 1),
            "action": torch.stack(cols[1], 1),
            "next": after,
            "collector": {"mask": mask},
        }
        if drawer is not None:
            out["action_log_prob"] = drawer.noise_log_prob(torch.stack(cols[2], 1))
        elif cols[2][0] is not None:
            out["action_log_prob"] = torch.stack(cols[2], 1)
        if windows:
            out["observation_history"] = torch.stack(windows, 1)
        return TensorDict(out, batch_size=mask.shape, device=obs.device)

    def _env_rollout(self) -> TensorDictBase:
        data = self.env.rollout(
            self.max_steps, self.policy, break_when_any_done=False, break_when_all_done=True
        )
        if self.unbatched:
            data = data.unsqueeze(0)
        done = data.get(("next", "done")).squeeze(-1)
        # A step is valid when no earlier step of its row was done.
        mask = (done.cumsum(1) - done.long()) == 0
        data.set(("collector", "mask"), mask)
        data.set(("next", "reward"), data.get(("next", "reward")) * mask.unsqueeze(-1))
        return data

    # ------------------------------------------------------------------------- BaseCollector
    def iterator(self) -> Iterator[TensorDictBase]:
        while self.total_batches is None or self.batches < self.total_batches:
            yield self.rollout()

    def shutdown(
        self, timeout: float | None = None, close_env: bool = True, raise_on_error: bool = True
    ) -> None:
        return None

    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        return int(self.env.set_seed(seed, static_seed=static_seed) or seed)

    def state_dict(self) -> OrderedDict:
        return OrderedDict(frames=self.frames, batches=self.batches)

    def load_state_dict(self, state_dict: OrderedDict) -> None:
        self.frames = int(state_dict["frames"])
        self.batches = int(state_dict["batches"])

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(rows={self.num_rows}, max_steps={self.max_steps}, "
            f"fast={self._fast_env is not None}, batches={self.batches})"
        )


def episode_returns(batch: TensorDictBase) -> torch.Tensor:
    """Undiscounted return of each episode of a collected batch, ``[E]``: of each row of an
    ``[m, T]`` masked batch, of each trajectory of any other layout (see
    :func:`~llirl.collectors.layout.as_episodes`; an episode cut by the batch's ends counts
    the part in the batch)."""
    episodes = as_episodes(batch)
    reward = episodes.get(("next", "reward")).squeeze(-1)
    mask = episodes.get(("collector", "mask"))
    return (reward * mask).sum(-1)
