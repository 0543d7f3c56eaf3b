"""The Gaussian MLP actor of the paper and the uniform exploration policy.

Both are ``TensorDictModuleBase`` modules (``observation`` in, ``action`` out), so they run in any
torchrl rollout or collector. They also offer :meth:`sample` on plain tensors, which samples and
computes the log-probability in a handful of tensor operations; constructing a
``torch.distributions`` object at every step costs about ten times the network itself at these
sizes, and :class:`~llirl.collectors.EpisodeCollector` calls ``sample`` on its hot path.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torch.distributions import Independent, Normal

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int],
    *,
    generator: torch.Generator | None = None,
) -> nn.Sequential:
    """An MLP with ReLU between layers, Xavier-uniform weights and zero biases.

    Args:
        generator: the generator of the initial weights; torch's global one when ``None``.
    """
    sizes = [in_dim, *hidden, out_dim]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        linear = nn.Linear(a, b)
        nn.init.xavier_uniform_(linear.weight, generator=generator)
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def diagonal_normal_log_prob(
    value: torch.Tensor, loc: torch.Tensor, log_scale: torch.Tensor
) -> torch.Tensor:
    """Log-density of a diagonal Gaussian, summed over the last dimension."""
    z = (value - loc) * torch.exp(-log_scale)
    return (-0.5 * z.pow(2) - log_scale - _LOG_SQRT_2PI).sum(-1)


def diagonal_normal(loc: torch.Tensor, log_std: torch.Tensor) -> Independent:
    """The diagonal Gaussian ``N(loc, exp(log_std)^2)`` as a ``torch.distributions`` object, the
    form torchrl losses (``ClipPPOLoss``) read through a policy's ``get_dist``."""
    return Independent(Normal(loc, log_std.exp().expand_as(loc)), 1)


def sample_diagonal_normal(
    loc: torch.Tensor, log_std: torch.Tensor, generator: torch.Generator | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Draws ``loc + std * eps`` and its log-density (summed over the last dimension).

    The log-density comes from the noise directly, which is exact and saves evaluating the
    density of the drawn action.
    """
    action, noise = draw_diagonal_normal(loc, log_std, generator)
    return action, noise_log_prob(noise, log_std)


def draw_diagonal_normal(
    loc: torch.Tensor, log_std: torch.Tensor, generator: torch.Generator | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(loc + std * eps, eps)``: the draw of :func:`sample_diagonal_normal` without its
    log-density, which :func:`noise_log_prob` gives for many steps at once."""
    noise = torch.randn(loc.shape, generator=generator, device=loc.device, dtype=loc.dtype)
    return loc + noise * log_std.exp(), noise


def noise_log_prob(noise: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """The log-density of the actions drawn with standard noise ``noise [..., A]``, summed over
    the last dimension; the same numbers for one step or a whole rollout's noise stacked (the
    terms are element-wise, the sum over each row's own ``A`` entries)."""
    return (-0.5 * noise.pow(2) - log_std - _LOG_SQRT_2PI).sum(-1)


class GaussianMLPActor(TensorDictModuleBase):
    """A state-conditioned Gaussian policy: MLP mean, state-independent learned log-std.

    Args:
        obs_dim: observation size.
        act_dim: action size.

    Keyword Args:
        hidden: hidden layer sizes. Defaults to ``(200, 200)``.
        init_std: initial standard deviation. Defaults to ``1.0``.
        generator: the generator actions are sampled from. Defaults to torch's global one.
        observation_key, action_key, log_prob_key: tensordict keys. Default to
            ``"observation"``, ``"action"``, ``"action_log_prob"``.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        *,
        hidden: Sequence[int] = (200, 200),
        init_std: float = 1.0,
        generator: torch.Generator | None = None,
        observation_key: str = "observation",
        action_key: str = "action",
        log_prob_key: str = "action_log_prob",
    ) -> None:
        super().__init__()
        if init_std <= 0:
            raise ValueError(f"init_std must be > 0, got {init_std}")
        self.in_keys = [observation_key]
        self.out_keys = ["loc", "scale", action_key, log_prob_key]
        self.observation_key, self.action_key, self.log_prob_key = (
            observation_key,
            action_key,
            log_prob_key,
        )
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.init_std = float(init_std)
        self.mean_net = mlp(self.obs_dim, self.act_dim, hidden)
        self.log_std = nn.Parameter(torch.full((self.act_dim,), math.log(init_std)))
        self.generator = generator

    def trunk(self) -> list[str]:
        """The ``state_dict`` prefixes of every layer of the mean network but the last: what a
        policy library can share while each cluster keeps its own output layer."""
        linear = [i for i, layer in enumerate(self.mean_net) if isinstance(layer, nn.Linear)]
        return [f"mean_net.{i}" for i in linear[:-1]]

    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Draws fresh initial weights (Xavier-uniform, zero biases, ``std = init_std``)."""
        for layer in self.mean_net:
            if isinstance(layer, nn.Linear):
                nn.init.xavier_uniform_(layer.weight, generator=generator)
                nn.init.zeros_(layer.bias)
        self.log_std.fill_(math.log(self.init_std))

    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Draws actions for a batch of observations; returns ``(action, log_prob)``."""
        return sample_diagonal_normal(self.mean_net(observation), self.log_std, self.generator)

    def draw(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(action, noise)``: :meth:`sample`'s draw, its log-density left to
        :meth:`noise_log_prob`, which a collector calls once on a whole rollout's noise (five
        small operations a step fewer on the hot path, the same numbers)."""
        return draw_diagonal_normal(self.mean_net(observation), self.log_std, self.generator)

    def noise_log_prob(self, noise: torch.Tensor) -> torch.Tensor:
        """The log-density of the actions :meth:`draw` made with ``noise [..., A]``."""
        return noise_log_prob(noise, self.log_std)

    def log_prob(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Log-probability of ``action`` given ``observation``, differentiable in the parameters."""
        return diagonal_normal_log_prob(action, self.mean_net(observation), self.log_std)

    def get_dist(self, tensordict: TensorDictBase) -> Independent:
        """The action distribution as a ``torch.distributions`` object (for torchrl losses)."""
        return diagonal_normal(self.mean_net(tensordict.get(self.observation_key)), self.log_std)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        loc = self.mean_net(tensordict.get(self.observation_key))
        action, log_prob = sample_diagonal_normal(loc, self.log_std, self.generator)
        tensordict.set("loc", loc)
        tensordict.set("scale", self.log_std.exp().expand_as(loc))
        tensordict.set(self.action_key, action)
        tensordict.set(self.log_prob_key, log_prob)
        return tensordict


class SideBySide:
    """Several weight sets of one :class:`GaussianMLPActor`, each on its own block of rows of one
    batch, sharing one noise draw: block ``b`` acts as the actor with ``policies[b]`` would,
    drawing from a generator in the same state, on an env of one block's rows.

    What one rollout over ``c`` blocks buys over ``c`` rollouts of one: the per-step cost of a
    small env and of the Python around it is paid once (every layer is one batched matrix
    product over the blocks). Only the actor's own :meth:`GaussianMLPActor.sample` is
    reproduced; :meth:`supports` says whether an actor is one.

    Args:
        actor: the actor whose structure the weight sets share (its own weights are not used).
        policies: ``c`` state dicts of ``actor``.
        generator: the generator of the shared noise; the global stream when ``None``.
    """

    history = 1

    def __init__(
        self,
        actor: GaussianMLPActor,
        policies: Sequence[Mapping[str, torch.Tensor]],
        generator: torch.Generator | None,
    ) -> None:
        if not self.supports(actor) or not policies:
            raise ValueError("SideBySide needs a GaussianMLPActor and at least one state dict")
        self.copies, self.generator = len(policies), generator
        self.layers: list[tuple[torch.Tensor, torch.Tensor] | nn.Module] = []
        for i, layer in enumerate(actor.mean_net):
            if isinstance(layer, nn.Linear):
                weight = torch.stack([p[f"mean_net.{i}.weight"] for p in policies])
                bias = torch.stack([p[f"mean_net.{i}.bias"] for p in policies])
                self.layers.append((bias.unsqueeze(1), weight.transpose(1, 2)))
            else:
                self.layers.append(layer)
        self.log_std = torch.stack([p["log_std"] for p in policies]).unsqueeze(1)  # [c, 1, A]

    @staticmethod
    def supports(actor: object) -> bool:
        """Whether ``actor`` samples as :class:`GaussianMLPActor` does, from a mean network of
        linear layers and parameter-free activations."""
        return (
            isinstance(actor, GaussianMLPActor)
            and type(actor).sample is GaussianMLPActor.sample
            and all(
                isinstance(layer, nn.Linear) or not any(True for _ in layer.parameters())
                for layer in actor.mean_net
            )
        )

    @torch.no_grad()
    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(action [c * k, A], log_prob [c * k])`` for ``c`` blocks of ``k`` rows."""
        x = observation.reshape(self.copies, -1, observation.shape[-1])
        for layer in self.layers:
            x = torch.baddbmm(layer[0], x, layer[1]) if isinstance(layer, tuple) else layer(x)
        # one draw of one block's shape, as each weight set's own rollout would draw it
        noise = torch.randn(x.shape[1:], generator=self.generator, device=x.device, dtype=x.dtype)
        action = x + noise * self.log_std.exp()
        log_prob = (-0.5 * noise.pow(2) - self.log_std - _LOG_SQRT_2PI).sum(-1)
        return action.reshape(-1, action.shape[-1]), log_prob.reshape(-1)


class UniformPolicy(TensorDictModuleBase):
    """Actions uniform in a box, ignoring the observation: the exploration policy of LLIRL.

    Args:
        low: lower bound of every action coordinate.
        high: upper bound.
        act_dim: action size.

    Keyword Args:
        generator: the generator actions are drawn from. Defaults to torch's global one.
    """

    def __init__(
        self,
        low: float,
        high: float,
        act_dim: int,
        *,
        generator: torch.Generator | None = None,
        observation_key: str = "observation",
        action_key: str = "action",
        log_prob_key: str = "action_log_prob",
    ) -> None:
        super().__init__()
        if not high > low:
            raise ValueError(f"need high > low, got low={low}, high={high}")
        self.in_keys = [observation_key]
        self.out_keys = [action_key, log_prob_key]
        self.observation_key, self.action_key, self.log_prob_key = (
            observation_key,
            action_key,
            log_prob_key,
        )
        self.low, self.high, self.act_dim = float(low), float(high), int(act_dim)
        self.generator = generator

    def sample(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        shape = (*observation.shape[:-1], self.act_dim)
        u = torch.rand(shape, generator=self.generator, device=observation.device)
        action = self.low + (self.high - self.low) * u
        log_prob = torch.full(
            shape[:-1], -self.act_dim * math.log(self.high - self.low), device=observation.device
        )
        return action, log_prob

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action, log_prob = self.sample(tensordict.get(self.observation_key))
        tensordict.set(self.action_key, action)
        tensordict.set(self.log_prob_key, log_prob)
        return tensordict
