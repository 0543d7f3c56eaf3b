"""Bayesian linear regression on random features, summarised by sufficient statistics.

The model of one cluster of :class:`~llirl.mixture.conjugate.EnvModelMixture`: targets
``y = Phi w + e`` on a fixed feature map ``Phi`` (:class:`RandomFeatures`), with a normal-inverse-
gamma prior (``w ~ N(0, s^2 / alpha)`` per output, ``s^2 ~ IG(1, b0)``). Everything the mixture
needs of such a model comes from four statistics, ``(n, Phi^T Phi, Phi^T Y, diag(Y^T Y))``
(:func:`sums`): its log marginal likelihood and posterior (:func:`posterior`), Student-t noise
weights (:func:`student_t_weights`) and the empirical-Bayes choice of the feature lengthscale and
prior precision (:func:`choose_hyperparameters`). Functions of tensors only, batched over leading
dimensions; the mixture keeps the statistics and decides what they mean.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from llirl.errors import NumericalError

#: The candidates of the feature lengthscale and the prior precision that are not given: the pair
#: with the largest marginal likelihood of the first period's data is kept for the run.
LENGTHSCALES: tuple[float, ...] = (0.1, 0.2, 0.3, 0.5, 1.0, 2.0)
PRIOR_PRECISIONS: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)
#: The choice reads at most this many samples of the first period, spread over all of it.
CHOICE_SAMPLES = 1024
#: Reweighting steps of the Student-t noise's per-sample weights.
ROBUST_STEPS = 3
#: The median absolute deviation of a Gaussian times this is its standard deviation.
MAD_TO_STD = 1.4826

Statistics = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]


class RandomFeatures(nn.Module):
    """``phi(z) = [1, z, sqrt(2 / K) cos(z W + b)]`` with ``W ~ N(0, 1 / (l^2 d))``.

    The frequencies are scaled by the input width ``d`` so that ``lengthscale`` is relative to the
    typical norm of a normalised input, whatever its width.

    Args:
        in_dim: the input width ``d``.
        num_features: ``K``, the number of random Fourier features (``0``: a linear model).
        lengthscale: ``l``.
        generator: draws the frequencies and phases.
    """

    weight: torch.Tensor
    phase: torch.Tensor
    lengthscale: torch.Tensor

    def __init__(
        self,
        in_dim: int,
        num_features: int,
        lengthscale: float,
        *,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        weight = torch.randn(in_dim, num_features, generator=generator, dtype=torch.float64)
        phase = torch.rand(num_features, generator=generator, dtype=torch.float64) * 2 * math.pi
        self.register_buffer("weight", weight / math.sqrt(in_dim))
        self.register_buffer("phase", phase)
        self.register_buffer("lengthscale", torch.tensor(float(lengthscale), dtype=torch.float64))
        self.in_dim, self.num_features = int(in_dim), int(num_features)

    @property
    def out_dim(self) -> int:
        return 1 + self.in_dim + self.num_features

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        z = z.to(torch.float64)
        ones = z.new_ones(z.shape[0], 1)
        waves = torch.cos(z @ (self.weight / self.lengthscale) + self.phase)
        waves = waves * math.sqrt(2.0 / max(self.num_features, 1))
        return torch.cat([ones, z, waves], dim=-1)


def sums(phi: torch.Tensor, yn: torch.Tensor, weight: torch.Tensor | None = None) -> Statistics:
    """``(n, Phi^T Phi, Phi^T Y, diag(Y^T Y))`` of a batch, each sample's terms scaled by its
    precision weight (``None``: unweighted)."""
    n = torch.tensor(float(phi.shape[0]), dtype=torch.float64, device=phi.device)
    if weight is None:
        return n, phi.T @ phi, phi.T @ yn, (yn * yn).sum(0)
    weighted = phi * weight.unsqueeze(-1)
    return n, weighted.T @ phi, weighted.T @ yn, (weight.unsqueeze(-1) * yn * yn).sum(0)


def evidence(
    n: torch.Tensor,
    logdet: torch.Tensor,
    fit: torch.Tensor,
    square: torch.Tensor,
    f: int,
    alpha: torch.Tensor,
    min_sigma: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(log marginal summed over outputs, b_n, a_n)`` from ``log|Lambda|`` ``[...]`` and the fit
    term ``y^T Phi Lambda^-1 Phi^T y`` ``[..., D]``.

    For each output: ``-n/2 log 2 pi + F/2 log alpha - 1/2 log|Lambda| + a0 log b0 - a_n log b_n
    + lgamma(a_n) - lgamma(a0)`` with ``Lambda = alpha I + Phi^T Phi``, ``a_n = a0 + n / 2`` and
    ``b_n = b0 + (y^T y - y^T Phi Lambda^-1 Phi^T y) / 2``, ``a0 = 1``, ``b0 = min_sigma^2``.
    """
    a0, b0 = 1.0, min_sigma**2
    b_n = (b0 + 0.5 * (square - fit)).clamp_min(b0 * 1e-6)
    a_n = a0 + 0.5 * n
    per_output = (
        -0.5 * n.unsqueeze(-1) * math.log(2 * math.pi)
        + 0.5 * f * torch.log(alpha).to(logdet).unsqueeze(-1)
        - 0.5 * logdet.unsqueeze(-1)
        + a0 * math.log(b0)
        - a_n.unsqueeze(-1) * torch.log(b_n)
        + torch.lgamma(a_n).unsqueeze(-1)
        - math.lgamma(a0)
    )
    return per_output.sum(-1), b_n, a_n


def posterior(
    n: torch.Tensor,
    gram: torch.Tensor,
    cross: torch.Tensor,
    square: torch.Tensor,
    alpha: float,
    min_sigma: float,
    *,
    scratch: bool = False,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(log marginal [...], posterior-mean weights [..., F, D], posterior-mean noise variance
    b_n / a_n [..., D])`` of statistics batched over leading dimensions, from one Cholesky
    factorisation each. With ``scratch``, ``gram`` is a temporary of the caller's and is
    overwritten by its factor (the joint statistics of every cluster are tens of MB: one buffer
    instead of three).

    Raises:
        NumericalError: ``alpha I + gram`` is not positive definite.
    """
    f = gram.shape[-1]
    if scratch:
        gram.diagonal(dim1=-2, dim2=-1).add_(alpha)
        info = torch.empty(gram.shape[:-2], dtype=torch.int32, device=gram.device)
        chol, info = torch.linalg.cholesky_ex(gram, out=(gram, info))
    else:
        eye = torch.eye(f, dtype=gram.dtype, device=gram.device)
        chol, info = torch.linalg.cholesky_ex(gram + alpha * eye)
    if bool((info != 0).any()):
        raise NumericalError("environment-model precision (not positive definite)")
    mean = torch.cholesky_solve(cross, chol)
    logdet = 2 * torch.log(torch.diagonal(chol, dim1=-2, dim2=-1)).sum(-1)
    fit = (cross * mean).sum(-2)
    value, b_n, a_n = evidence(n, logdet, fit, square, f, torch.as_tensor(alpha), min_sigma)
    return value, mean, b_n / a_n.unsqueeze(-1)


def student_t_weights(
    phi: torch.Tensor, yn: torch.Tensor, nu: float, alpha: float, min_sigma: float
) -> torch.Tensor:
    """Each sample's precision weight under Student-t noise with ``nu`` degrees of freedom.

    Student-t noise is a Gaussian whose precision is scaled per sample by a latent ``w``; its
    expectation given the sample, ``(nu + D) / (nu + sum_d e_d^2 / sigma_d^2)``, is found by
    :data:`ROBUST_STEPS` reweighting steps against the batch's own posterior-mean fit (EM for the
    t-distribution). A step no smooth model of this data fits (a wall that zeroes the velocity, a
    clipped state, a termination) gets a weight near zero, so that it neither inflates the noise
    estimate, which would hide every real difference, nor counts as evidence against a cluster.
    """
    width = yn.shape[-1]
    eye = torch.eye(phi.shape[-1], dtype=phi.dtype, device=phi.device)
    weight = torch.ones(phi.shape[0], dtype=phi.dtype, device=phi.device)
    floor = (min_sigma * 1e-3) ** 2
    for step in range(ROBUST_STEPS):
        _, gram, cross, _ = sums(phi, yn, weight)
        error = yn - phi @ torch.linalg.solve(gram + alpha * eye, cross)
        if step == 0:  # a scale the outliers cannot inflate: the median absolute error
            variance = (MAD_TO_STD * error.abs().median(0).values).pow(2)
        else:
            variance = (weight.unsqueeze(-1) * error.pow(2)).sum(0) / weight.sum()
        weight = (nu + width) / (nu + (error.pow(2) / variance.clamp_min(floor)).sum(-1))
    return weight


def choose_hyperparameters(
    features: RandomFeatures,
    zn: torch.Tensor,
    yn: torch.Tensor,
    lengthscales: tuple[float, ...],
    precisions: tuple[float, ...],
    min_sigma: float,
) -> tuple[float, float]:
    """Empirical Bayes: the ``(lengthscale, prior precision)`` of the grid with the largest
    marginal likelihood of the normalised batch ``(zn, yn)`` (at most :data:`CHOICE_SAMPLES` of
    its rows, spread over all of it); ``features`` is left at the chosen lengthscale.

    One batched Cholesky factorisation per lengthscale serves every precision (``alpha I +
    Phi^T Phi`` for each ``alpha`` at once: half the time of one eigendecomposition, which would
    serve them too).
    """
    alphas = torch.tensor(precisions, dtype=torch.float64)
    if zn.shape[0] > CHOICE_SAMPLES:
        rows = torch.linspace(0, zn.shape[0] - 1, CHOICE_SAMPLES, device=zn.device).long()
        zn, yn = zn[rows], yn[rows]
    best = (-math.inf, lengthscales[0], float(alphas[0]))
    for lengthscale in lengthscales:
        features.lengthscale.fill_(lengthscale)
        n, gram, cross, square = sums(features(zn), yn)
        f = gram.shape[-1]
        shifted = gram.expand(len(alphas), f, f).clone()
        shifted.diagonal(dim1=-2, dim2=-1).add_(alphas.to(gram).unsqueeze(-1))
        chol, info = torch.linalg.cholesky_ex(shifted)  # [A, F, F]
        solved = torch.linalg.solve_triangular(chol, cross.expand(len(alphas), -1, -1),
                                               upper=False)  # fmt: skip
        fit = solved.pow(2).sum(-2)  # [A, D]: C^T (alpha I + G)^-1 C
        logdet = 2 * torch.log(torch.diagonal(chol, dim1=-2, dim2=-1)).sum(-1)  # [A]
        values, _, _ = evidence(n.expand(len(alphas)), logdet, fit, square, f, alphas, min_sigma)
        values = torch.where(info == 0, values, -math.inf)
        i = int(values.argmax())
        if float(values[i]) > best[0]:
            best = (float(values[i]), lengthscale, float(alphas[i]))
    features.lengthscale.fill_(best[1])
    return best[1], best[2]


__all__ = [
    "CHOICE_SAMPLES",
    "LENGTHSCALES",
    "PRIOR_PRECISIONS",
    "RandomFeatures",
    "choose_hyperparameters",
    "evidence",
    "posterior",
    "student_t_weights",
    "sums",
]
