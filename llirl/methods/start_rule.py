"""Which policy a period starts from: LLIRL's start rule, one object with one tie rule.

At a period's start LLIRL (``start: compare``) runs one batch of ``m`` episodes with each
candidate policy on the new environment and compares their returns:

- ``"last"``: the policy trained last, which CA would carry on with;
- ``"cluster"``: the inferred cluster's own policy;
- ``"graft"``: the cluster's policy with some entries (by default its output layer on the trunk
  trained last) taken from the last one, when a graft is configured.

The candidates' batches share their random numbers (the same action noise and initial states,
see :class:`PolicyComparison`), so the difference of two candidates'
returns, episode by episode, shows the difference the policies make with much less of the
noise of one batch. The running policy goes on unless a candidate is clearly better: its mean
return higher by more than ``margin`` standard errors of that paired difference. The one tie
rule: in doubt the policy that is running goes on.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import nn
from torchrl.envs import EnvBase, TransformedEnv

from llirl.collectors.episodes import EpisodeCollector, episode_returns
from llirl.collectors.layout import MASK_KEY
from llirl.envs.batched import BatchedTaskEnv
from llirl.policies.exploration import sampling_from
from llirl.policies.gaussian import SideBySide

#: The start candidates, in the order their batches are drawn.
StartChoice = Literal["cluster", "last", "graft"]
START_CANDIDATES: tuple[StartChoice, ...] = ("cluster", "last", "graft")


def paired_lead(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    """``(mean of a - b, its standard error)`` over paired episodes (``[m]`` returns each, the
    same random numbers row by row); the error is 0 for one episode."""
    if a.shape != b.shape or a.dim() != 1 or not a.numel():
        raise ValueError(
            f"paired returns need two [m] tensors of one size, got {list(a.shape)} and "
            f"{list(b.shape)}"
        )
    diff = a.double() - b.double()
    se = float(diff.std() / math.sqrt(diff.numel())) if diff.numel() > 1 else 0.0
    return float(diff.mean()), se


@dataclass(frozen=True)
class StartRule:
    """The start of a period from the candidates' episode returns.

    The running policy (``"last"``) goes on unless the graft beats it clearly; the cluster's own
    policy, whose trunk has missed the periods since it was stored (and which on a new cluster
    is only a copy of another environment's), then has to beat clearly whichever of the two
    is kept.

    Args:
        margin: "clearly better" is higher by more than this many standard errors of the paired
            difference. Defaults to ``1.0``; ``0`` takes any strictly higher mean.
        cluster_margin: the margin the cluster's own policy must clear; ``None`` (the default):
            ``margin``. Starting from it sets aside the trunk trained since it was stored, a
            cost one batch does not show, so a larger margin keeps that trunk going where the
            cluster's policy is only a little better.
    """

    margin: float = 1.0
    cluster_margin: float | None = None

    def __post_init__(self) -> None:
        for name, value in (("margin", self.margin), ("cluster_margin", self.cluster_margin)):
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")

    def better(self, a: torch.Tensor, b: torch.Tensor, margin: float | None = None) -> bool:
        """Whether returns ``a`` beat the paired ``b`` clearly (strictly, beyond ``margin``
        standard errors; ``None``: :attr:`margin`)."""
        lead, se = paired_lead(a, b)
        return lead > (self.margin if margin is None else margin) * se

    def choose(self, returns: Mapping[str, torch.Tensor]) -> StartChoice:
        """The start among the candidates' paired returns; ``returns`` holds ``"last"`` and any
        of ``"cluster"`` and ``"graft"`` (a candidate equal to the running policy is left out:
        it is the last policy)."""
        if "last" not in returns or set(returns) - set(START_CANDIDATES):
            raise ValueError(
                f"returns must hold 'last' and any of {START_CANDIDATES}, got {sorted(returns)}"
            )
        keep: StartChoice = "last"
        graft = returns.get("graft")
        if graft is not None and self.better(graft, returns["last"]):
            keep = "graft"
        own = returns.get("cluster")
        if own is not None and self.better(own, returns[keep], self.cluster_margin):
            return "cluster"
        return keep


__all__ = ["START_CANDIDATES", "StartChoice", "StartRule", "paired_lead"]


class PolicyComparison:
    """Measures how well policies start on the new environment: the episode returns of one
    batch of ``m`` episodes each, run on a scratch copy of the actor, every candidate's batch
    with the same random numbers.

    Common random numbers: the candidates' action noise is drawn from one seed (a fresh one per
    comparison, from ``generator``) and the env's initial states from one state of its
    generator, so that two candidates' returns, episode by episode, differ by what the policies
    do rather than by the luck of a batch (see :mod:`~llirl.methods.start_rule`). An actor
    without a ``generator`` of its own draws from the global stream, which is seeded the same
    way for each candidate and put back afterwards.

    Args:
        env: the (batched) environment of the period.
        actor: the live actor; a copy of it runs the candidates, the actor itself is not touched.

    Keyword Args:
        generator: the generator of the comparisons' seeds; a stream of its own, so that
            comparing policies does not move the exploration's (and with uniform exploration the
            clusters stay independent of the learner). ``None``: the global stream.
        max_steps: the episode length cap; needed for an env other than the project's (see
            :class:`~llirl.collectors.EpisodeCollector`).
        make_env: ``make_env(rows)``, a fresh env of the run's kind with ``rows`` rows. Given
            (``method=llirl`` gives it), the candidates run side by side in one rollout of one
            block of ``m`` rows each (:class:`~llirl.policies.gaussian.SideBySide`; the env's
            :attr:`~llirl.envs.BatchedTaskEnv.replicas` gives each block the same initial
            states): the same random numbers, and the same returns (to float rounding), as
            one batch per candidate, for about the cost of one on small envs. Used where it
            applies (a :class:`~llirl.envs.BatchedTaskEnv` with reset-only transforms, an actor
            that :meth:`~llirl.policies.gaussian.SideBySide.supports`); one batch per
            candidate otherwise.
    """

    def __init__(
        self,
        env: Any,
        actor: nn.Module,
        *,
        generator: torch.Generator | None = None,
        max_steps: int | None = None,
        make_env: Callable[[int], BatchedTaskEnv] | None = None,
    ) -> None:
        self.scratch = copy.deepcopy(actor)
        self.collector = EpisodeCollector(env, self.scratch, max_steps=max_steps)
        self.generator = generator
        self.make_env = make_env
        self._wide: dict[int, EpisodeCollector] = {}  # by number of candidates, built once

    def _env_generator(self) -> torch.Generator | None:
        env = self.collector.env
        base = env.base_env if isinstance(env, TransformedEnv) else env
        return getattr(base, "generator", None) if isinstance(base, BatchedTaskEnv) else None

    def returns(
        self, policies: Mapping[str, dict[str, torch.Tensor]]
    ) -> tuple[dict[str, torch.Tensor], int]:
        """``({name: episode returns [m]}, env steps of all batches)``: one batch with each
        policy's weights, in the mapping's order, all on the same random numbers."""
        seed = int(torch.randint(2**62, (1,), generator=self.generator))
        device = self.collector.env.device or "cpu"
        wide = self._side_by_side(len(policies))
        if wide is not None:
            return self._returns_side_by_side(wide, policies, seed, device)
        env_generator = self._env_generator()
        env_state = None if env_generator is None else env_generator.get_state()
        out: dict[str, torch.Tensor] = {}
        steps = 0
        for name, policy in policies.items():
            if env_generator is not None and env_state is not None:
                env_generator.set_state(env_state)
            self.scratch.load_state_dict(policy)
            noise = torch.Generator(device=device).manual_seed(seed)
            with sampling_from(self.scratch, noise), torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)  # what draws from the global stream draws the same
                batch = self.collector.rollout()
            out[name] = episode_returns(batch).double()
            steps += int(batch.get(MASK_KEY).sum())
        return out, steps

    def _side_by_side(self, count: int) -> EpisodeCollector | None:
        """The collector of one rollout of ``count`` candidates side by side, ``None`` where
        that does not apply (see ``make_env``)."""
        if self.make_env is None or count < 2 or self.collector._fast_env is None:
            return None
        if not SideBySide.supports(self.scratch):
            return None
        wide = self._wide.get(count)
        if wide is None:
            rows = count * self.collector.num_rows
            env = self.make_env(rows)
            if not isinstance(env, BatchedTaskEnv) or env.num_rows != rows:
                raise ValueError(f"make_env({rows}) must return a BatchedTaskEnv of {rows} rows")
            env.replicas = count
            wide = self._wide[count] = EpisodeCollector(
                env, self.scratch, max_steps=self.collector.max_steps
            )
        return wide

    def _returns_side_by_side(
        self,
        wide: EpisodeCollector,
        policies: Mapping[str, dict[str, torch.Tensor]],
        seed: int,
        device: torch.device | str,
    ) -> tuple[dict[str, torch.Tensor], int]:
        """:meth:`returns` in one rollout: the period's env's task and generator lent to the
        wide env, whose blocks start where the period's env would."""
        base = self.collector._fast_env
        env = wide._fast_env
        assert base is not None and isinstance(env, BatchedTaskEnv)
        env.set_task(base.task.repeat(len(policies), 1))
        env.set_generator(self._env_generator())
        noise = torch.Generator(device=device).manual_seed(seed)
        wide.policy = SideBySide(self.scratch, list(policies.values()), noise)  # type: ignore[arg-type]
        try:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                batch = wide.rollout()
        finally:
            env.set_generator(None)
        m, out = self.collector.num_rows, {}
        for b, name in enumerate(policies):
            # each block's batch cut where its own rollout would have stopped: a float sum
            # over more (masked) steps would round differently
            block = batch[b * m : (b + 1) * m]
            length = int(block.get(MASK_KEY).sum(-1).max())
            out[name] = episode_returns(block[:, :length]).double()
        return out, int(batch.get(MASK_KEY).sum())

    def state_dict(self) -> dict[str, Any]:
        generator = None if self.generator is None else self.generator.get_state()
        return {"collector": self.collector.state_dict(), "generator": generator}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.collector.load_state_dict(state["collector"])
        if self.generator is not None and state.get("generator") is not None:
            self.generator.set_state(state["generator"])


#: The hook's ``comparison`` and ``graft`` default: what ``method=llirl`` uses, where it applies.
AUTO = "auto"


def default_comparison(
    explorer: Any, actor: nn.Module, generator: torch.Generator | None
) -> PolicyComparison | None:
    """``method=llirl``'s start comparison for a hand-built hook: one batch per candidate on the
    explorer's env (an :class:`~llirl.collectors.EpisodeCollector`'s, or a torchrl collector's,
    with the collector's episode length). ``None`` (every period starts from the cluster's
    policy) when the explorer shows no env, or an unbatched one: a batch of one episode has no
    standard error to judge "clearly better" by."""
    env = getattr(explorer, "env", None)
    if not isinstance(env, EnvBase) or env.batch_size.numel() < 2 or len(env.batch_size) > 1:
        return None
    if isinstance(explorer, EpisodeCollector):
        return PolicyComparison(env, actor, generator=generator, max_steps=explorer.max_steps)
    frames = int(getattr(explorer, "requested_frames_per_batch", 0) or 0)
    steps = frames // env.batch_size.numel()
    return PolicyComparison(env, actor, generator=generator, max_steps=steps) if steps else None


def default_graft(actor: nn.Module) -> tuple[str, ...]:
    """``method=llirl``'s graft, ``[trunk, log_std]``, for an actor that names its trunk
    (``trunk()``, as :class:`~llirl.policies.GaussianMLPActor`) and has a ``log_std``; none
    for any other actor."""
    trunk = getattr(actor, "trunk", None)
    if not callable(trunk) or "log_std" not in actor.state_dict():
        return ()
    return (*trunk(), "log_std")


def start_settings(
    comparison: PolicyComparison | str | None,
    graft: Sequence[str] | str,
    explorer: Any,
    actor: nn.Module,
    generator: torch.Generator | None,
) -> tuple[PolicyComparison | None, tuple[str, ...]]:
    """The hook's ``(comparison, graft)``, each ``"auto"`` replaced by ``method=llirl``'s."""
    if isinstance(comparison, str) and comparison != AUTO:
        raise ValueError(
            f"comparison must be a PolicyComparison, None or {AUTO!r}, got {comparison!r}"
        )
    if isinstance(graft, str) and graft != AUTO:
        raise ValueError(f"graft must be a list of actor entries or {AUTO!r}, got {graft!r}")
    if isinstance(comparison, str):
        comparison = default_comparison(explorer, actor, generator)
    return comparison, default_graft(actor) if isinstance(graft, str) else tuple(graft)
