"""The integrated autocorrelation time behind ``likelihood="ess"``, against hand values."""

from __future__ import annotations

import pytest
import torch

from llirl.mixture.information import autocorrelation, integrated_time


def _ar1(rho: float, steps: int, seed: int = 0) -> torch.Tensor:
    """``x_t = rho x_{t-1} + e_t``: its integrated time is ``(1 + rho) / (1 - rho)``."""
    noise = torch.randn(steps, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    x = torch.zeros(steps, dtype=torch.float64)
    for t in range(1, steps):
        x[t] = rho * x[t - 1] + noise[t]
    return x


def test_autocorrelation_by_hand():
    # x = [1, -1, 1, -1] centred is itself; lag-1 pairs: 3 products of -1 over 3 pairs -> -1
    # (over the lag-0 mean square, 1); lag 2: 2 products of +1 over 2 pairs -> +1
    rho = autocorrelation(torch.tensor([[1.0, -1.0, 1.0, -1.0]]))
    assert torch.allclose(rho[0, :3], torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64))
    # two episodes [1, 2] and [3, 4]: mean 2.5, centred [-1.5, -0.5 | 0.5, 1.5]; lag-0 mean
    # square 1.25; lag 1 pairs only inside each episode: (-1.5 * -0.5 + 0.5 * 1.5) / 2 = 0.75
    rho = autocorrelation(torch.tensor([[1.0, 2.0, 3.0, 4.0]]), torch.tensor([0, 0, 1, 1]))
    assert rho[0, 1].item() == pytest.approx(0.75 / 1.25)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_integrated_time_of_an_ar1_series(rho):
    tau = float(integrated_time(_ar1(rho, 20_000).view(1, -1)))
    assert tau == pytest.approx((1 + rho) / (1 - rho), rel=0.15)


def test_a_constant_or_tiny_series_counts_every_step_once():
    assert integrated_time(torch.ones(1, 50)).item() == 1.0
    assert integrated_time(torch.tensor([[0.3]])).item() == 1.0


def test_no_rows_give_no_times():
    """The first period has no models: ``[0, N]`` ratios give ``[0]`` times (the FFT of an empty
    batch is an error)."""
    assert integrated_time(torch.zeros(0, 30), torch.arange(30) // 10).shape == (0,)


def test_cutting_a_trajectory_changes_little_and_order_within_episodes_is_kept():
    x = _ar1(0.8, 4_000, seed=1).view(1, -1)
    whole = float(integrated_time(x))
    cut = float(integrated_time(x, torch.arange(4_000) // 400))  # 10 episodes of 400
    assert cut == pytest.approx(whole, rel=0.1)
    # the same episodes interleaved in the batch: only the order within each episode matters
    episodes = torch.arange(4_000) % 2
    order = torch.cat([torch.arange(0, 4_000, 2), torch.arange(1, 4_000, 2)])
    a = integrated_time(x[:, order], episodes[order])
    assert torch.allclose(a, integrated_time(x, episodes))
