"""What every mixture of environment models shares: the inference record, the protocol the
LLIRL hooks need, and :class:`MixtureBase` (the CRP prior, the normalisers, the posterior and the
scoring of a batch).

Two families build on it: :class:`~llirl.mixture.conjugate.EnvModelMixture` (the default:
Bayesian linear models on random features, an exact online posterior) and
:class:`~llirl.mixture.mlp.MLPEnvMixture` (the paper's MLPs trained by EM).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import torch
from torch import nn

from llirl.choices import LikelihoodMode, check_settings
from llirl.errors import NumericalError
from llirl.mixture.crp import CRPPrior
from llirl.mixture.normaliser import Normaliser

#: Clusters whose posterior is below this get no M-step: their update would be this small anyway.
MIN_POSTERIOR = 1e-6


@dataclass
class InferenceResult:
    """What one period's inference found (lists for JSON).

    ``cluster`` and the positions of the per-cluster lists count from 0, as
    :attr:`~llirl.methods.ClusterInferenceHook.assignments` and
    :attr:`~llirl.methods.PolicyLibrary.active` do: the Python objects are 0-based. The run
    files and summaries count from 1 (``clusters.jsonl``'s ``record["cluster"]`` is
    ``cluster + 1``, its ``record["period"]`` the hook's ``period + 1``); the numbering is kept
    as it is because scripts that read the run files rely on it.
    """

    log_prior: list[float]
    log_likelihood: list[float]
    initial_log_posterior: list[float]
    initial_posterior: list[float]
    expanded: bool
    posterior: list[float]
    updated_log_likelihood: list[float]
    cluster: int
    num_clusters: int
    em_steps: int
    num_samples: int
    noise_std: list[float] | None = None
    #: ``likelihood="ess"``: the integrated autocorrelation time of each cluster's per-step
    #: log-likelihood ratios against the new cluster, then of the new cluster's own
    integrated_time: list[float] | None = None
    #: with a resolution: each cluster's distance from the period, in units of the resolution
    distance: list[float] | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class ScoreResult:
    """A batch scored without changing the mixture (:meth:`MixtureBase.score`)."""

    log_likelihood: list[float]
    posterior: list[float]
    cluster: int


class Mixture(Protocol):
    """What the LLIRL hooks and method need of a mixture: one :meth:`infer` per period, data
    known to come from a cluster (:meth:`absorb`), a batch scored without a change
    (:meth:`score`), and its size."""

    @property
    def num_clusters(self) -> int: ...

    def infer(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> InferenceResult: ...

    def absorb(self, x: torch.Tensor, y: torch.Tensor, cluster: int) -> None: ...

    def score(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> ScoreResult: ...


def normalise_log(log_weights: torch.Tensor) -> torch.Tensor:
    """``softmax`` in float64: the posterior from log-prior plus log-likelihood."""
    w = log_weights.to(torch.float64)
    return torch.exp(w - torch.logsumexp(w, dim=0))


def episode_sum(per_sample: torch.Tensor, episodes: torch.Tensor | None) -> torch.Tensor:
    """``[L, N] -> [L]``: the mean over each episode's samples, summed over episodes (one
    episode when ``episodes`` is ``None``)."""
    if episodes is None:
        return per_sample.mean(-1)
    _, index = torch.unique(episodes, return_inverse=True)
    count = torch.bincount(index).to(per_sample)
    totals = per_sample.new_zeros(per_sample.shape[0], count.numel())
    totals.index_add_(1, index, per_sample)
    return (totals / count).sum(-1)


def check_batch(
    x: torch.Tensor,
    y: torch.Tensor,
    episodes: torch.Tensor | None,
    in_dim: int,
    out_dim: int,
    device: torch.device,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Refuses a batch of the wrong shape or kind, naming what is wrong; casts floats to float32
    on ``device``."""
    for name, value, width, setting in (("x", x, in_dim, "in_dim"), ("y", y, out_dim, "out_dim")):
        if not isinstance(value, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(value).__name__}")
        if not value.is_floating_point():
            raise TypeError(f"{name} must hold floating-point values, got {value.dtype}")
        if value.ndim != 2 or value.shape[-1] != width:
            raise ValueError(
                f"{name} must have shape [N, {setting}={width}], got {list(value.shape)}"
            )
    if x.shape[0] != y.shape[0]:
        raise ValueError(f"x and y hold {x.shape[0]} and {y.shape[0]} samples")
    if x.shape[0] == 0:
        raise ValueError("no samples: the period's data holds no complete window")
    if episodes is not None and tuple(episodes.shape) != (x.shape[0],):
        raise ValueError(f"episodes must have shape [N={x.shape[0]}], got {list(episodes.shape)}")
    x = x.detach().to(device, torch.float32)
    y = y.detach().to(device, torch.float32)
    if not (bool(torch.isfinite(x).all()) and bool(torch.isfinite(y).all())):
        raise NumericalError("environment-model data (not finite)")
    return x, y, None if episodes is None else episodes.detach().to(device)


class MixtureBase(nn.Module):
    """The part of a mixture of environment models every family shares.

    It holds the CRP prior over clusters, the input and target normalisers (fitted on the first
    period's data, then frozen), the likelihood's units, and the device; it gives the posterior
    over clusters (eq. 16) and the scoring of a batch without a change. A family adds its models,
    :meth:`log_likelihood`, :meth:`infer` and :meth:`absorb`.

    Args:
        in_dim: model input width, ``h * (obs_dim + act_dim)``.
        out_dim: model output width.

    Keyword Args:
        zeta: CRP concentration, ``>= 0`` (``inf``: a new cluster every period).
        likelihood: the units of a period's log-likelihood (see the family).
        temperature: the scale of the ``"mean"`` log-likelihood.
        hard_counts: CRP table sizes from assignments instead of posterior sums.
        normalise: models on inputs and targets scaled by the first period's statistics.
        device: where the statistics or models live.
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        *,
        zeta: float,
        likelihood: LikelihoodMode,
        temperature: float,
        hard_counts: bool,
        normalise: bool,
        device: str | torch.device,
    ) -> None:
        super().__init__()
        check_settings(likelihood=likelihood, temperature=temperature, zeta=zeta)
        for name, count in (("in_dim", in_dim), ("out_dim", out_dim)):
            if int(count) < 1:
                raise ValueError(f"{name} must be >= 1, got {count}")
        self.in_dim, self.out_dim = int(in_dim), int(out_dim)
        self.likelihood_mode = likelihood
        self.temperature = float(temperature)
        self.device = torch.device(device)
        self.prior = CRPPrior(zeta, hard_counts=hard_counts)
        self.x_norm = Normaliser(self.in_dim, enabled=normalise)
        self.y_norm = Normaliser(self.out_dim, enabled=normalise)

    @property
    def num_clusters(self) -> int:
        raise NotImplementedError

    def log_likelihood(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The log-likelihood of a batch under each existing cluster, ``[L]``; changes nothing."""
        raise NotImplementedError

    def infer(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> InferenceResult:
        """Algorithm 1's inference for one period (see the family)."""
        raise NotImplementedError

    def absorb(self, x: torch.Tensor, y: torch.Tensor, cluster: int) -> None:
        """Adds data known to come from ``cluster`` (see the family)."""
        raise NotImplementedError

    def settings(self) -> dict[str, Any]:
        """What this mixture judges a period with, as plain values for a run's files: the
        settings as given, and those it decides from the data (a family's own, such as the
        conjugate family's empirical-Bayes choices) once it has decided them, ``None`` before
        the first period. ``target_std`` is the first period's standard deviation of each
        target, the unit of the normalised models (``None`` before it, or unnormalised); an
        infinite ``zeta`` reads ``"inf"``, which JSON has no number for."""
        fitted = self.y_norm.fitted and self.y_norm.enabled
        zeta = self.prior.zeta
        return {
            "zeta": zeta if math.isfinite(zeta) else "inf",
            "hard_counts": self.prior.hard_counts,
            "likelihood": self.likelihood_mode,
            "temperature": self.temperature,
            "normalise": self.y_norm.enabled,
            "target_std": self.y_norm.std.tolist() if fitted else None,
        }

    def posterior(self, log_likelihood: torch.Tensor, log_prior: torch.Tensor) -> torch.Tensor:
        """The posterior over clusters (eq. 16), normalised by log-sum-exp."""
        return normalise_log(log_likelihood.to(torch.float64) + log_prior.to(torch.float64))

    def score(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> ScoreResult:
        """The likelihood of a batch under each existing cluster, the posterior over them (the
        CRP's new-cluster mass left out) and the most probable one; changes nothing.

        Raises:
            ValueError: the mixture has no cluster yet, or the batch has the wrong shape.
        """
        if not self.num_clusters:
            raise ValueError("the mixture has no cluster yet: call infer() on a period first")
        log_lik = self.log_likelihood(x, y, episodes)
        posterior = self.posterior(log_lik, self.prior.log_prior()[: self.num_clusters])
        return ScoreResult(log_lik.tolist(), posterior.tolist(), int(posterior.argmax()))


__all__ = [
    "MIN_POSTERIOR",
    "InferenceResult",
    "Mixture",
    "MixtureBase",
    "ScoreResult",
    "check_batch",
    "episode_sum",
    "normalise_log",
]
