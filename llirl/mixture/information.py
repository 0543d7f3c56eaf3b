"""How much independent information a period's data holds: the integrated autocorrelation time.

Consecutive steps of one trajectory are not independent draws: the agent's path, and a model's
error along it, carry over from step to step. Summing per-step log-likelihoods as if they were
independent (eq. 11) then counts one piece of evidence many times, and counting one unit per
episode makes the answer depend on where the exploration was cut into episodes. The quantity that
does neither is the effective sample size ``N / tau`` of the series whose sum is the evidence,
with ``tau`` its integrated autocorrelation time, as MCMC diagnostics estimate it for a chain:

``tau = 1 + 2 sum_{k >= 1} rho_k``,

with ``rho_k`` the autocorrelation at lag ``k`` pooled over trajectories (lags never cross an
episode boundary) and the sum truncated by Geyer's initial monotone sequence estimator: pairs
``rho_{2k} + rho_{2k+1}`` are summed while they stay positive, each capped by the one before
(Geyer, *Practical Markov chain Monte Carlo*, Statistical Science 1992). The estimate depends on
the transitions, not on their labels: cutting one trajectory into ten only drops the lags that
cross a cut.
"""

from __future__ import annotations

import torch


def as_trajectories(
    series: torch.Tensor, episodes: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """``[L, N]`` values of samples in time order within each episode -> ``([L, E, T] padded
    with zeros, lengths [E])``. The samples of one episode need not be contiguous; their order
    within the episode is kept."""
    if episodes is None:
        episodes = torch.zeros(series.shape[-1], dtype=torch.long, device=series.device)
    order = torch.sort(episodes, stable=True).indices
    series, episodes = series[:, order], episodes[order]
    _, lengths = torch.unique_consecutive(episodes, return_counts=True)
    steps = int(lengths.max())
    mask = torch.arange(steps, device=series.device).unsqueeze(0) < lengths.unsqueeze(1)
    padded = series.new_zeros(series.shape[0], lengths.numel(), steps)
    padded[:, mask] = series
    return padded, lengths


def autocorrelation(series: torch.Tensor, episodes: torch.Tensor | None = None) -> torch.Tensor:
    """The autocorrelation ``rho_k`` of each row of ``series`` ``[L, N]`` at lags
    ``0 .. T - 1`` (``T``: the longest episode), ``[L, T]``.

    Each row is centred on its mean over all samples (differences between episodes are part of
    what correlates the steps of one episode); the autocovariance at lag ``k`` averages the
    products of pairs ``k`` steps apart inside one episode, computed for all lags at once with an
    FFT. A constant row has ``rho_0 = 1`` and zero elsewhere.
    """
    centred = series.to(torch.float64)
    centred = centred - centred.mean(-1, keepdim=True)
    padded, lengths = as_trajectories(centred, episodes)
    steps = padded.shape[-1]
    spectrum = torch.fft.rfft(padded, n=2 * steps, dim=-1)
    products = torch.fft.irfft(spectrum * spectrum.conj(), n=2 * steps, dim=-1)[..., :steps]
    lags = torch.arange(steps, device=series.device)
    pairs = (lengths.unsqueeze(1) - lags.unsqueeze(0)).clamp_min(0).sum(0).to(products)
    covariance = products.sum(1) / pairs.clamp_min(1)
    variance = covariance[:, :1]
    flat = variance <= 1e-300
    rho = covariance / torch.where(flat, torch.ones_like(variance), variance)
    return torch.where(flat, (lags == 0).to(rho).expand_as(rho), rho)


def integrated_time(series: torch.Tensor, episodes: torch.Tensor | None = None) -> torch.Tensor:
    """The integrated autocorrelation time of each row of ``series`` ``[L, N]``, ``[L]``, in
    ``[1, N]`` (Geyer's initial monotone sequence; see the module docstring).

    Args:
        series: one value per sample and row, the samples of each episode in time order.
        episodes: the episode of each sample ``[N]``; ``None``: one episode.
    """
    if series.shape[0] == 0:  # no models yet (the first period): nothing to measure
        return series.new_ones(0, dtype=torch.float64)
    rho = autocorrelation(series, episodes)
    pairs = rho.shape[-1] // 2
    if pairs == 0:
        return rho.new_ones(rho.shape[0])
    gamma = rho[:, 0 : 2 * pairs : 2] + rho[:, 1 : 2 * pairs : 2]
    positive = (gamma > 0).to(torch.int64).cumprod(-1).bool()
    gamma = torch.where(positive, gamma, torch.zeros_like(gamma))
    gamma = torch.where(positive, torch.cummin(gamma, dim=-1).values, torch.zeros_like(gamma))
    tau = 2 * gamma.sum(-1) - 1
    return tau.clamp(min=1.0, max=float(series.shape[-1]))
