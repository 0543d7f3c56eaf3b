"""``TaskSchedule``: the transform that changes the environment from period to period.

A lifelong run is a sequence of stationary environments ``M_1, ..., M_T``. The schedule holds
their task vectors and applies task ``t`` to every row of the wrapped environment when the loop
calls :meth:`TaskSchedule.set_period`. In its randomising mode it instead draws a fresh task for
every row at each reset, which is domain randomisation (and MAML's meta-batch) in one batch.

The task is never written into the observation: the agent is not told which environment it is in.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, Transform

from llirl.envs.batched import BatchedTaskEnv
from llirl.envs.tasks import TaskSampler


class TaskSchedule(Transform):
    """Holds a run's task sequence and applies one task per period to a batched environment.

    Args:
        tasks: the task sequence ``[T, task_dim]``, or ``None`` when only randomising.

    Keyword Args:
        sampler: the task distribution used in randomising mode.
        randomize: start in randomising mode. Defaults to ``False``.
        generator: the generator the randomising mode draws from. Defaults to a new one seeded
            with 0, so that a schedule is reproducible even when none is given.

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from llirl.envs import NavigationEnv
        >>> schedule = TaskSchedule(torch.tensor([[0.3, 0.3], [-0.3, 0.1]]))
        >>> env = TransformedEnv(NavigationEnv("goal", batch_size=4), schedule)
        >>> schedule.set_period(1)
        >>> env.base_env.task[0].tolist()
        [-0.30000001192092896, 0.10000000149011612]
    """

    def __init__(
        self,
        tasks: torch.Tensor | None = None,
        *,
        sampler: TaskSampler | None = None,
        randomize: bool = False,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__(in_keys=[], out_keys=[])
        if tasks is not None:
            tasks = torch.as_tensor(tasks, dtype=torch.float32)
            if tasks.dim() != 2 or tasks.shape[0] < 1:
                raise ValueError(f"tasks must have shape [T, task_dim], got {list(tasks.shape)}")
            if not bool(torch.isfinite(tasks).all()):
                raise ValueError("tasks contain non-finite values")
        if randomize and sampler is None:
            raise ValueError("randomize=True needs a sampler")
        self.register_buffer("tasks", tasks if tasks is not None else torch.zeros(0, 0))
        self.sampler = sampler
        self.randomize = bool(randomize)
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.period: int | None = None

    # --------------------------------------------------------------------------- schedule
    @property
    def num_periods(self) -> int:
        return int(self.tasks.shape[0])

    @property
    def env(self) -> BatchedTaskEnv:
        """The batched base environment this schedule drives."""
        parent = self.parent
        if parent is None:
            raise RuntimeError("TaskSchedule is not attached to an environment")
        base: EnvBase = parent.base_env
        if not isinstance(base, BatchedTaskEnv):
            raise TypeError(f"TaskSchedule drives a BatchedTaskEnv, got {type(base).__name__}")
        return base

    def current_task(self) -> torch.Tensor:
        """The task of the current period."""
        if self.period is None:
            raise RuntimeError("no period set: call set_period(t) first")
        return self.tasks[self.period]

    def set_period(self, t: int) -> None:
        """Makes period ``t`` (0-based) current and applies its task to every row.

        Leaves randomising mode, so that the loop's periods always run on their own task.
        """
        if not 0 <= int(t) < self.num_periods:
            raise IndexError(f"period {t} outside [0, {self.num_periods})")
        self.period = int(t)
        self.randomize = False
        self.env.set_task(self.tasks[self.period])

    def set_randomize(self, randomize: bool = True) -> None:
        """Switches randomising mode (a fresh task per row at every reset) on or off."""
        if randomize and self.sampler is None:
            raise ValueError("randomising needs a sampler")
        self.randomize = bool(randomize)
        if not randomize and self.period is not None:
            self.env.set_task(self.tasks[self.period])

    # ------------------------------------------------------------------------ transform hooks
    def _reset_env_preprocess(self, tensordict: TensorDictBase | None) -> TensorDictBase | None:
        # Runs before the base environment resets, so that the new task is in place when the
        # initial state is drawn.
        if self.randomize:
            env = self.env
            rows: torch.Tensor | None = None
            if tensordict is not None and "_reset" in tensordict:
                rows = tensordict.get("_reset").reshape(env.num_rows).to(torch.bool)
            n = env.num_rows if rows is None else int(rows.sum())
            if n:
                assert self.sampler is not None
                env.set_task(self.sampler.sample(n, self.generator), rows)
        return tensordict

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return tensordict_reset

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict

    # ----------------------------------------------------------------------------- state
    def get_extra_state(self) -> dict[str, Any]:
        return {
            "period": self.period,
            "randomize": self.randomize,
            "generator": self.generator.get_state(),
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.period = state["period"]
        self.randomize = bool(state["randomize"])
        self.generator.set_state(state["generator"])
        if self.period is not None and not self.randomize and self.parent is not None:
            self.env.set_task(self.tasks[self.period])

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # The task sequence may differ in length from the one this schedule was built with.
        key = prefix + "tasks"
        if key in state_dict:
            self.tasks = state_dict[key].clone()
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num_periods={self.num_periods}, period={self.period}, "
            f"randomize={self.randomize})"
        )
