"""MAML: a meta-policy trained to adapt in a few policy-gradient steps, restarted every period.

Meta-training (Finn et al. 2017, policy-gradient form): each meta-iteration draws
``meta_batch`` tasks and runs them as one batched rollout, ``m`` rows per task. The inner loop
adapts a copy of the meta-parameters per task with ``inner_steps`` steps of the same update the
lifelong loop uses at execution time (REINFORCE, plain gradient step of ``inner_lr`` after a
gradient-norm clip), each on fresh episodes of the adapted policies; the outer step is a plain
policy gradient of the adapted policies' REINFORCE loss on new episodes, taken with Adam on the
meta-parameters. Second order by default: the outer gradient flows through the inner steps;
``first_order=true`` drops that. Parameters are handled functionally with ``torch.func``
(``functional_call``, ``grad``, ``vmap`` over tasks), never copied in and out of modules.
"""

from __future__ import annotations

import functools
import operator
from typing import TYPE_CHECKING, Any

import torch
from torch.func import functional_call, grad, vmap

from llirl.collectors.episodes import EpisodeCollector
from llirl.errors import NumericalError
from llirl.methods.base import RunContext
from llirl.methods.pretrained import PretrainedRestart
from llirl.objectives.reinforce import reinforce_objective
from llirl.policies.gaussian import (
    GaussianMLPActor,
    diagonal_normal_log_prob,
    sample_diagonal_normal,
)

if TYPE_CHECKING:
    from tensordict import TensorDictBase

    from llirl.envs.batched import BatchedTaskEnv

Params = dict[str, torch.Tensor]


def actor_log_prob(actor: GaussianMLPActor, params: Params, obs: torch.Tensor, act: torch.Tensor):
    """``log pi(act | obs)`` of ``actor`` with ``params`` in place of its own (functional)."""
    net = {k[len("mean_net.") :]: v for k, v in params.items() if k.startswith("mean_net.")}
    loc = functional_call(actor.mean_net, net, (obs,))
    return diagonal_normal_log_prob(act, loc, params["log_std"])


class TaskBatchedPolicy:
    """Samples rows ``k * m .. (k + 1) * m`` with task ``k``'s parameters (``[K, ...]`` each)."""

    def __init__(
        self, actor: GaussianMLPActor, params: Params, tasks: int, generator: torch.Generator
    ) -> None:
        self.actor, self.params, self.tasks, self.generator = actor, params, tasks, generator
        net = {k[len("mean_net.") :]: v for k, v in params.items() if k.startswith("mean_net.")}
        self._net = net
        self._loc = vmap(lambda p, o: functional_call(actor.mean_net, p, (o,)))

    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        k = self.tasks
        obs = observation.reshape(k, -1, observation.shape[-1])
        loc = self._loc(self._net, obs)  # [K, m, act]
        log_std = self.params["log_std"].unsqueeze(1).expand_as(loc)
        action, log_prob = sample_diagonal_normal(loc, log_std, self.generator)
        return action.reshape(observation.shape[0], -1), log_prob.reshape(-1)


class MAML(PretrainedRestart):
    """Model-agnostic meta-learning of the universal policy, then restart-and-adapt.

    Keyword Args:
        meta_batch: tasks per meta-iteration. Defaults to ``16``.
        inner_lr: the inner step size. Defaults to ``0.02`` (the learner's).
        inner_steps: inner steps per task. Defaults to ``1``.
        inner_max_grad_norm: gradient-norm clip of the inner step (``None``: none).
            Defaults to ``1.0`` (the learner's).
        first_order: drop the second-order terms of the meta-gradient. Defaults to ``False``.
        outer_lr: Adam's step size on the meta-parameters. Defaults to ``1e-3``.
        pretrain_checkpoint_s: seconds between saves of the meta-training's progress into the
            run directory (``0``: after every meta-iteration); a resumed run continues from the
            last one. Defaults to ``60``.
        pretrain_iterations: meta-iterations.
        pretrain_cache, pretrain_cache_dir: as for Robust.
    """

    name = "maml"

    def __init__(
        self,
        *,
        meta_batch: int = 16,
        inner_lr: float = 0.02,
        inner_steps: int = 1,
        inner_max_grad_norm: float | None = 1.0,
        first_order: bool = False,
        outer_lr: float = 1e-3,
        pretrain_checkpoint_s: float = 60.0,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if meta_batch < 1 or inner_steps < 1 or not inner_lr > 0 or not outer_lr > 0:
            raise ValueError("meta_batch, inner_steps >= 1 and inner_lr, outer_lr > 0 needed")
        if not float(pretrain_checkpoint_s) >= 0:
            raise ValueError(f"pretrain_checkpoint_s must be >= 0, got {pretrain_checkpoint_s}")
        self.pretrain_checkpoint_s = float(pretrain_checkpoint_s)
        self.meta_batch, self.inner_lr, self.inner_steps = (
            int(meta_batch),
            float(inner_lr),
            int(inner_steps),
        )
        self.inner_max_grad_norm = (
            None if inner_max_grad_norm is None else float(inner_max_grad_norm)
        )
        self.first_order, self.outer_lr = bool(first_order), float(outer_lr)

    def cache_settings(self) -> dict[str, Any]:
        return {
            **super().cache_settings(),
            "meta_batch": self.meta_batch,
            "inner_lr": self.inner_lr,
            "inner_steps": self.inner_steps,
            "inner_max_grad_norm": self.inner_max_grad_norm,
            "first_order": self.first_order,
            "outer_lr": self.outer_lr,
        }

    # ------------------------------------------------------------------------- the maths
    def task_loss(self, params: Params, data: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """The REINFORCE loss of one task's episodes ``(obs, action, reward, mask)``."""
        obs, act, reward, mask = data
        log_prob = actor_log_prob(self.run.actor, params, obs, act)
        return reinforce_objective(log_prob, reward, mask, self.run.info.gamma)

    @staticmethod
    def task_data(batch: TensorDictBase) -> tuple[torch.Tensor, ...]:
        """The tensors :meth:`task_loss` reads, with a leading task dimension."""
        return (
            batch["observation"],
            batch["action"],
            batch["next", "reward"].squeeze(-1),
            batch["collector", "mask"],
        )

    def inner_step(self, params: Params, data: tuple[torch.Tensor, ...]) -> Params:
        """One adaptation step per task: ``params`` and ``data`` have a leading task dimension.

        ``theta_k - inner_lr * clip(grad L_k(theta_k))``, with the gradient of each task's loss
        computed functionally (``vmap(grad(...))``), differentiable through when second order.
        """
        grads = vmap(grad(self.task_loss))(params, data)
        if self.first_order:
            grads = {k: g.detach() for k, g in grads.items()}
        if self.inner_max_grad_norm is not None:
            # summed left to right, as the builtin sum would (which types as int | Tensor)
            squares = [g.flatten(1).pow(2).sum(-1) for g in grads.values()]
            norm = torch.sqrt(functools.reduce(operator.add, squares))
            scale = (self.inner_max_grad_norm / (norm + 1e-6)).clamp(max=1.0)
            grads = {k: g * scale.view(-1, *([1] * (g.dim() - 1))) for k, g in grads.items()}
        return {k: params[k] - self.inner_lr * grads[k] for k in params}

    def _rollout(self, collector: EpisodeCollector, params: Params, generator) -> TensorDictBase:
        collector.policy = TaskBatchedPolicy(
            self.run.actor, {k: v.detach() for k, v in params.items()}, self.meta_batch, generator
        )
        batch = collector.rollout()
        return batch.reshape(self.meta_batch, -1, batch.shape[-1])

    def meta_loss(
        self,
        env: BatchedTaskEnv,
        tasks: torch.Tensor,
        collector: EpisodeCollector,
        generator: torch.Generator,
    ) -> tuple[torch.Tensor, int]:
        """One meta-iteration's outer loss on ``tasks`` (``[meta_batch, task_dim]``), and the env
        steps it took: ``inner_steps`` adaptation steps per task from the meta-parameters, each
        on fresh episodes, then the adapted policies' REINFORCE loss on new episodes."""
        env.set_task(tasks.repeat_interleave(self.run.info.episodes, dim=0))
        meta = dict(self.run.actor.named_parameters())
        fast = {name: p.unsqueeze(0).expand(self.meta_batch, *p.shape) for name, p in meta.items()}
        steps = 0
        for _ in range(self.inner_steps):
            batch = self._rollout(collector, fast, generator)
            steps += int(batch["collector", "mask"].sum())
            fast = self.inner_step(fast, self.task_data(batch))
        batch = self._rollout(collector, fast, generator)
        steps += int(batch["collector", "mask"].sum())
        return vmap(self.task_loss)(fast, self.task_data(batch)).mean(), steps

    def pretrain(self, run: RunContext, generator: torch.Generator) -> int:
        m, k = run.info.episodes, self.meta_batch
        env = run.make_env(k * m, generator)
        sampler = env.task_sampler()
        collector = EpisodeCollector(env, run.actor)
        meta = dict(run.actor.named_parameters())
        outer = torch.optim.Adam(meta.values(), lr=self.outer_lr)
        progress = self.track_progress(outer, generator, self.pretrain_checkpoint_s)
        done, steps = progress.restore()
        for it in range(done, self.pretrain_iterations):
            tasks = sampler.sample(k, generator)
            loss, used = self.meta_loss(env, tasks, collector, generator)
            steps += used
            if not torch.isfinite(loss):
                raise NumericalError("meta-training loss", iteration=it + 1)
            outer.zero_grad()
            loss.backward()
            if run.info.max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(list(meta.values()), float(run.info.max_grad_norm))
            outer.step()
            progress.iteration_done(it + 1, self.pretrain_iterations, steps)
        return steps
