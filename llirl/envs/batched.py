"""A torchrl ``EnvBase`` whose rows are independent episodes, each with its own task.

The lifelong methods put every episode of an iteration (and, for domain randomisation and MAML,
every task) in one batch, so the environment is a tensor program over ``batch_size=[m]`` rows.
Besides torchrl's ``reset``/``step`` it exposes the same dynamics on plain tensors
(:meth:`reset_rows`, :meth:`advance`), which is what :class:`~llirl.collectors.EpisodeCollector`
calls on its hot path: it skips the per-step tensordict and spec machinery, which costs several
times more than the dynamics themselves on environments this small.
"""

from __future__ import annotations

import abc

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

#: The key of what a step's reward was computed from (``BatchedTaskEnv.reward_input``).
REWARD_INPUT = "reward_input"


class BatchedTaskEnv(EnvBase):
    """Base class of the project's batched, task-conditioned environments.

    A subclass provides :attr:`task_dim`, the observation and action sizes and bounds, and the
    three tensor-level methods :meth:`_reset_state`, :meth:`_observe` and :meth:`_transition`.
    The base class turns them into torchrl's ``_reset``/``_step`` (with partial resets through the
    ``"_reset"`` entry), counts steps for the time limit, and holds the per-row task.

    Args:
        batch_size: the number of rows ``m`` (episodes run side by side).
        horizon: the time limit ``H``; a row is truncated after ``H`` steps.
        device: where the state lives. Defaults to ``"cpu"``.
    """

    task_dim: int
    obs_dim: int
    act_dim: int
    #: Width of what the reward depends on, published after every step as
    #: ``("next", "reward_input")`` (:meth:`reward_input`); 0: nothing published. The environment
    #: model ``gr`` predicts the reward from it.
    reward_input_dim: int = 0

    def __init__(
        self,
        batch_size: int,
        horizon: int,
        *,
        action_low: float,
        action_high: float,
        device: str | torch.device = "cpu",
    ) -> None:
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if int(horizon) < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        super().__init__(batch_size=torch.Size([int(batch_size)]), device=device)
        m = int(batch_size)
        self.horizon = int(horizon)
        self.action_low = float(action_low)
        self.action_high = float(action_high)
        observed = {"observation": Unbounded(shape=(m, self.obs_dim), device=self.device)}
        if self.reward_input_dim:
            observed[REWARD_INPUT] = Unbounded(shape=(m, self.reward_input_dim), device=self.device)
        self.observation_spec = Composite(observed, shape=(m,))
        self.action_spec = Bounded(
            low=self.action_low,
            high=self.action_high,
            shape=(m, self.act_dim),
            device=self.device,
        )
        self.reward_spec = Unbounded(shape=(m, 1), device=self.device)
        flag = Categorical(2, shape=(m, 1), dtype=torch.bool, device=self.device)
        self.full_done_spec = Composite(
            done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=(m,)
        )
        self._steps = torch.zeros(m, dtype=torch.long, device=self.device)
        #: The generator of random initial states (unused by deterministic resets).
        self.generator: torch.Generator | None = None
        #: The rows are this many blocks that a full reset puts at the same initial states (see
        #: :meth:`reset_rows`); 1: every row draws its own.
        self.replicas = 1
        self.task = self.default_task().to(self.device).expand(m, self.task_dim).clone()

    # ----------------------------------------------------------------------------- subclass API
    @abc.abstractmethod
    def default_task(self) -> torch.Tensor:
        """The task used until one is set, shape ``[task_dim]``."""

    @abc.abstractmethod
    def _reset_state(self, rows: torch.Tensor) -> None:
        """Puts the rows selected by the boolean mask ``rows`` at their initial state."""

    @abc.abstractmethod
    def _observe(self) -> torch.Tensor:
        """The current observation of every row, ``[m, obs_dim]``."""

    @abc.abstractmethod
    def _transition(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Advances every row by one step; returns ``(reward [m], terminated [m] bool)``."""

    def reward_input(self) -> torch.Tensor | None:
        """What the last step's reward of every row was computed from, ``[m, reward_input_dim]``
        (zeros before the first step), or ``None`` when the environment publishes nothing."""
        return None

    # ------------------------------------------------------------------------------- tasks
    @property
    def num_rows(self) -> int:
        return int(self.batch_size[0])

    def set_task(self, task: torch.Tensor, rows: torch.Tensor | None = None) -> None:
        """Sets the task of all rows (``task`` of shape ``[task_dim]``) or of some rows.

        Args:
            task: ``[task_dim]`` for one task broadcast to the selected rows, or ``[k, task_dim]``
                with one task per selected row.
            rows: a boolean mask ``[m]`` or index tensor; ``None`` selects every row.
        """
        task = torch.as_tensor(task, dtype=torch.float32, device=self.device)
        if task.shape[-1] != self.task_dim or task.dim() > 2:
            raise ValueError(
                f"{type(self).__name__} expects tasks of width {self.task_dim}, "
                f"got shape {list(task.shape)}"
            )
        if not bool(torch.isfinite(task).all()):
            raise ValueError(f"task has non-finite values: {task.tolist()}")
        if rows is None:
            self.task = task.expand(self.num_rows, self.task_dim).clone()
        else:
            self.task[rows] = task

    def set_generator(self, generator: torch.Generator | None) -> None:
        """Sets the generator that random initial states are drawn from (a run's ``env``
        stream); environments whose resets are deterministic ignore it."""
        self.generator = generator

    # --------------------------------------------------------------------- tensor-level API
    def reset_rows(self, rows: torch.Tensor | None = None) -> torch.Tensor:
        """Resets the selected rows (all when ``None``) and returns every row's observation.

        With :attr:`replicas` ``= c > 1`` a full reset draws the first block's initial states
        and replays the same draws for every other block of ``m / c`` rows: each block starts
        where an env of ``m / c`` rows would, from the same generator state (common random
        numbers for policies run side by side, one per block). The generator ends where that
        one env's reset leaves it."""
        if rows is None:
            if self.replicas > 1:
                self._reset_replicated()
                self._steps.zero_()
                return self._observe()
            rows = torch.ones(self.num_rows, dtype=torch.bool, device=self.device)
        self._reset_state(rows)
        self._steps[rows] = 0
        return self._observe()

    def _reset_replicated(self) -> None:
        copies, generator = self.replicas, self.generator
        if self.num_rows % copies:
            raise ValueError(f"replicas={copies} does not divide the {self.num_rows} rows")
        block = self.num_rows // copies
        # without a generator of its own, a reset draws from the global stream
        state = torch.get_rng_state() if generator is None else generator.get_state()
        for b in range(copies):
            if generator is None:
                torch.set_rng_state(state)
            else:
                generator.set_state(state)
            rows = torch.zeros(self.num_rows, dtype=torch.bool, device=self.device)
            rows[b * block : (b + 1) * block] = True
            self._reset_state(rows)

    def advance(
        self, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step of every row on plain tensors.

        Returns:
            ``(observation [m, obs_dim], reward [m], terminated [m], truncated [m])``.
        """
        reward, terminated = self._transition(action)
        self._steps.add_(1)  # in place: assigning an attribute goes through EnvBase.__setattr__
        truncated = (self._steps >= self.horizon) & ~terminated
        return self._observe(), reward, terminated, truncated

    # ------------------------------------------------------------------------ torchrl API
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        rows = None
        if tensordict is not None and "_reset" in tensordict:
            rows = tensordict.get("_reset").reshape(self.num_rows).to(torch.bool)
        obs = self.reset_rows(rows)
        false = torch.zeros(self.num_rows, 1, dtype=torch.bool, device=self.device)
        out = {"observation": obs, "done": false, "terminated": false.clone(),
               "truncated": false.clone()}  # fmt: skip
        if self.reward_input_dim:
            out[REWARD_INPUT] = obs.new_zeros(self.num_rows, self.reward_input_dim)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs, reward, terminated, truncated = self.advance(tensordict.get("action"))
        out = {
            "observation": obs,
            "reward": reward.unsqueeze(-1),
            "done": (terminated | truncated).unsqueeze(-1),
            "terminated": terminated.unsqueeze(-1),
            "truncated": truncated.unsqueeze(-1),
        }
        reward_input = self.reward_input()
        if reward_input is not None:
            out[REWARD_INPUT] = reward_input
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        # The dynamics are deterministic; all randomness is in the tasks and the policies,
        # which draw from their own generators.
        return None


__all__ = ["REWARD_INPUT", "BatchedTaskEnv"]
