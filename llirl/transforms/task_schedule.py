"""``TaskSchedule``: the transform that changes the environment from period to period.

A lifelong run is a sequence of stationary environments ``M_1, ..., M_T``. The schedule holds
their task vectors and applies task ``t`` to every row of the wrapped environment when the loop
calls :meth:`TaskSchedule.set_period`. In its randomising mode it instead draws a fresh task for
every row at each reset, which is domain randomisation (and MAML's meta-batch) in one batch.

The task is never written into the observation: the agent is not told which environment it is in.

How a task reaches the environment is a small protocol, one of three (checked when the schedule
is attached, naming them when none applies):

1. ``apply_task(env, task, rows)``, a callable given to the schedule: it sets ``task`` on the
   wrapped (base) env, for the rows in the boolean mask ``rows`` (``None``: all rows); ``task``
   is ``[task_dim]`` when every row gets the same one, ``[n, task_dim]`` for ``n`` rows. Any
   env, no subclass: ``lambda env, task, rows: setattr(env.unwrapped, "g", float(task[0]))``.
2. The env's own ``set_task(task, rows)`` method, with the same meaning (the project's
   :class:`~llirl.envs.BatchedTaskEnv` has it).
3. ``task_key``: the task travels *in the reset tensordict* under that key, so that it reaches
   the workers of a ``ParallelEnv`` (or the sub-envs of a ``SerialEnv``); each worker env reads it
   with a :class:`TaskFromReset` transform. Applied at resets only: a period's episodes start on
   its task once the collector resets (``reset_at_each_iter=True``). The only protocol for a
   ``SerialEnv`` / ``ParallelEnv``: the other two are refused on a batched env, whose sub-envs a
   task set on the batched env itself never reaches.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Composite, Unbounded
from torchrl.envs import EnvBase, Transform
from torchrl.envs.batched_envs import BatchedEnvBase

from llirl.envs.batched import BatchedTaskEnv
from llirl.envs.tasks import TaskSampler

#: ``apply_task(env, task, rows)``: sets ``task`` on ``env`` for the ``rows`` mask (``None``: all).
TaskSetter = Callable[[EnvBase, torch.Tensor, "torch.Tensor | None"], None]


class TaskSchedule(Transform):
    """Holds a run's task sequence and applies one task per period to a batched environment.

    Args:
        tasks: the task sequence ``[T, task_dim]``, or ``None`` when only randomising.

    Keyword Args:
        sampler: the task distribution used in randomising mode.
        randomize: start in randomising mode. Defaults to ``False``.
        generator: the generator the randomising mode draws from. Defaults to a new one seeded
            with 0, so that a schedule is reproducible even when none is given.
        apply_task: ``apply_task(env, task, rows)`` sets a task on the base env (protocol 1
            above). Defaults to the env's ``set_task`` method.
        task_key: write the task into every reset's tensordict under this key instead
            (protocol 3), for worker envs that read it with :class:`TaskFromReset`.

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
        apply_task: TaskSetter | None = None,
        task_key: NestedKey | None = None,
    ) -> None:
        super().__init__(in_keys=[], out_keys=[])
        if apply_task is not None and task_key is not None:
            raise ValueError("give apply_task or task_key, not both")
        if apply_task is not None and not callable(apply_task):
            raise TypeError(f"apply_task must be callable, got {type(apply_task).__name__}")
        self.apply_task = apply_task
        self.task_key = task_key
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
    def env(self) -> EnvBase:
        """The base environment this schedule drives."""
        parent = self.parent
        if parent is None:
            raise RuntimeError("TaskSchedule is not attached to an environment")
        base: EnvBase = parent.base_env
        self._check_protocol(base)
        return base

    @property
    def num_rows(self) -> int:
        base = self.env
        return (
            base.num_rows if isinstance(base, BatchedTaskEnv) else max(base.batch_size.numel(), 1)
        )

    def _check_protocol(self, base: EnvBase) -> None:
        if isinstance(base, BatchedEnvBase) and self.task_key is None:
            # Checked first: any attribute look-up on a batched env that is not running yet
            # (``set_task``, ``unwrapped``) recurses in torchrl's ``__getattr__``.
            self._refuse_batched(base)
        if (
            self.apply_task is None
            and self.task_key is None
            and not callable(getattr(base, "set_task", None))
        ):
            raise TypeError(
                f"TaskSchedule cannot set a task on a {type(base).__name__}: give it "
                "apply_task=(env, task, rows) -> None, or task_key=... with a TaskFromReset on "
                "the worker envs, or use an env with a set_task(task, rows) method"
            )

    def _refuse_batched(self, base: BatchedEnvBase) -> None:
        """Refuses protocols 1 and 2 on a ``SerialEnv`` / ``ParallelEnv``: its sub-envs live
        behind it (in other processes for a ``ParallelEnv``), so a task set on the batched env
        itself never reaches them; only a reset's tensordict does."""
        route = "apply_task=..." if self.apply_task is not None else "the env's set_task"
        raise TypeError(
            f"TaskSchedule cannot set a task on a {type(base).__name__} through {route}: a "
            "batched torchrl env does not pass it on to its sub-envs. For a batched env, put "
            'the task in the reset tensordict: TaskSchedule(tasks, task_key="task") on the '
            "outer env and TaskFromReset(apply_task, task_dim) in each worker env, with "
            "reset_at_each_iter=True on the collectors (docs/examples/llirl_on_stock_parts.py "
            "does exactly that)"
        )

    def set_container(self, container: Any) -> None:
        super().set_container(container)
        parent = self.parent
        if parent is not None:  # refuse an env it cannot drive now, not at the first period
            self._check_protocol(parent.base_env)

    def _set_task(self, task: torch.Tensor, rows: torch.Tensor | None = None) -> None:
        """Sets ``task`` on ``rows`` now (protocols 1 and 2; protocol 3 waits for a reset)."""
        if self.task_key is not None:
            return
        if self.apply_task is not None:
            self.apply_task(self.env, task, rows)
        else:
            self.env.set_task(task, rows)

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
        self._set_task(self.tasks[self.period])

    def set_randomize(self, randomize: bool = True) -> None:
        """Switches randomising mode (a fresh task per row at every reset) on or off."""
        if randomize and self.sampler is None:
            raise ValueError("randomising needs a sampler")
        self.randomize = bool(randomize)
        if not randomize and self.period is not None:
            self._set_task(self.tasks[self.period])

    # ------------------------------------------------------------------------ transform hooks
    def _reset_env_preprocess(self, tensordict: TensorDictBase | None) -> TensorDictBase | None:
        # Runs before the base environment resets, so that the new task is in place when the
        # initial state is drawn.
        if self.randomize:
            num_rows = self.num_rows
            rows: torch.Tensor | None = None
            if tensordict is not None and "_reset" in tensordict:
                rows = tensordict.get("_reset").reshape(num_rows).to(torch.bool)
            n = num_rows if rows is None else int(rows.sum())
            if n:
                assert self.sampler is not None
                sampled = self.sampler.sample(n, self.generator)
                if self.task_key is None:
                    self._set_task(sampled, rows)
                    return tensordict
                task = sampled.new_zeros(num_rows, sampled.shape[-1])
                task[rows if rows is not None else slice(None)] = sampled
                return self._carry(tensordict, task)
        elif self.task_key is not None and self.period is not None:
            return self._carry(tensordict, self.tasks[self.period].expand(self.num_rows, -1))
        return tensordict

    def _carry(self, tensordict: TensorDictBase | None, task: torch.Tensor) -> TensorDictBase:
        """The reset tensordict with ``task`` ``[rows, task_dim]`` at :attr:`task_key`."""
        base = self.env
        if tensordict is None:
            tensordict = TensorDict({}, batch_size=base.batch_size, device=base.device)
        assert self.task_key is not None
        task = task.to(tensordict.device or task.device)
        tensordict.set(self.task_key, task.reshape(*base.batch_size, task.shape[-1]))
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
            self._set_task(self.tasks[self.period])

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


class TaskFromReset(Transform):
    """Worker side of protocol 3: applies the task a reset's tensordict carries.

    Put it on each worker env of a ``SerialEnv`` / ``ParallelEnv`` whose outer env has a
    ``TaskSchedule(task_key=...)``; it declares the key in the env's state spec, so that torchrl
    moves it to the workers with the rest of the reset's input, and calls
    ``apply_task(base_env, task, None)`` before the base env resets.

    Args:
        apply_task: ``apply_task(env, task, rows)``, as for :class:`TaskSchedule`.
        task_dim: the task's width.

    Keyword Args:
        task_key: the key the task travels under. Defaults to ``"task"``.

    Examples:
        >>> from torchrl.envs import GymEnv, SerialEnv, TransformedEnv
        >>> def gravity(env, task, rows):
        ...     env.unwrapped.g = float(task.reshape(-1)[0])
        >>> def make():
        ...     return TransformedEnv(GymEnv("Pendulum-v1"), TaskFromReset(gravity, 1))
        >>> env = TransformedEnv(SerialEnv(2, make), TaskSchedule(torch.tensor([[2.0]]),
        ...                      task_key="task"))
    """

    def __init__(self, apply_task: TaskSetter, task_dim: int, *, task_key: NestedKey = "task"):
        super().__init__(in_keys=[], out_keys=[])
        if not callable(apply_task):
            raise TypeError(f"apply_task must be callable, got {type(apply_task).__name__}")
        if int(task_dim) < 1:
            raise ValueError(f"task_dim must be >= 1, got {task_dim}")
        self.apply_task, self.task_dim, self.task_key = apply_task, int(task_dim), task_key

    def transform_state_spec(self, state_spec: Composite) -> Composite:
        parent = self.parent
        shape = parent.batch_size if parent is not None else torch.Size([])
        state_spec[self.task_key] = Unbounded(shape=(*shape, self.task_dim))
        return state_spec

    def _reset_env_preprocess(self, tensordict: TensorDictBase | None) -> TensorDictBase | None:
        if tensordict is not None and self.task_key in tensordict.keys(include_nested=True):
            parent = self.parent
            assert parent is not None
            self.apply_task(parent.base_env, tensordict.get(self.task_key), None)
        return tensordict

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        if self.task_key in tensordict.keys(include_nested=True):
            tensordict_reset.set(self.task_key, tensordict.get(self.task_key))
        return tensordict_reset

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict
