"""The CRP prior, the likelihood, the posterior, the windows and EM against hand computations."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from llirl.mixture import CRPPrior, MLPEnvMixture, build_windows


def probs(crp: CRPPrior) -> list[float]:
    return crp.log_prior().exp().tolist()


def test_crp_prior_by_hand_soft_counts():
    crp = CRPPrior(zeta=1.0)
    assert probs(crp) == [1.0]  # before period 1: the first cluster for sure
    crp.observe(torch.tensor([1.0]))  # period 1 -> cluster 1
    assert probs(crp) == pytest.approx([1 / 2, 1 / 2])
    crp.observe(torch.tensor([0.7, 0.3]))  # period 2 opened cluster 2, posterior 0.7 / 0.3
    assert probs(crp) == pytest.approx([1.7 / 3, 0.3 / 3, 1 / 3])
    crp.observe(torch.tensor([0.2, 0.8]))  # period 3, no new cluster
    assert probs(crp) == pytest.approx([1.9 / 4, 1.1 / 4, 1 / 4])
    assert crp.counts.tolist() == pytest.approx([1.9, 1.1])


def test_crp_prior_hard_counts_and_concentration():
    crp = CRPPrior(zeta=2.0, hard_counts=True)
    crp.observe(torch.tensor([1.0]))
    assert probs(crp) == pytest.approx([1 / 3, 2 / 3])
    crp.observe(torch.tensor([0.4, 0.6]))  # counts as one period for cluster 2
    crp.observe(torch.tensor([0.9, 0.1]))
    assert crp.counts.tolist() == [2.0, 1.0]
    assert probs(crp) == pytest.approx([2 / 5, 1 / 5, 2 / 5])


def test_crp_zero_concentration_never_opens_a_cluster():
    crp = CRPPrior(zeta=0.0)
    crp.observe(torch.tensor([1.0]))
    assert crp.log_prior().tolist() == [0.0, -math.inf]


def test_crp_infinite_concentration_always_opens_a_cluster():
    crp = CRPPrior(zeta=math.inf)
    crp.observe(torch.tensor([1.0]))
    assert crp.log_prior().tolist() == [-math.inf, 0.0]


def test_crp_state_round_trip():
    crp = CRPPrior(zeta=1.5)
    crp.observe(torch.tensor([1.0]))
    crp.observe(torch.tensor([0.5, 0.5]))
    other = CRPPrior(zeta=1.5)
    other.load_state_dict(crp.state_dict())
    assert torch.equal(other.log_prior(), crp.log_prior())


#: The paper's settings of the MLP mixture (its defaults are method=llirl's).
PAPER = {"zeta": 1.0, "likelihood": "sum", "normalise": False}


class Constant(nn.Module):
    def __init__(self, value: list[float]) -> None:
        super().__init__()
        self.value = nn.Parameter(torch.tensor(value))

    def forward(self, x):
        return self.value.expand(x.shape[0], -1)


def _with_models(mix: MLPEnvMixture, *models: nn.Module) -> MLPEnvMixture:
    for m in models:
        mix._add(m)  # type: ignore[arg-type]
    return mix


def test_log_likelihood_by_hand():
    x = torch.zeros(3, 1)
    y = torch.tensor([[1.0, 0.0], [0.0, 0.0], [0.5, 0.5]])
    sigma = 0.5
    # squared errors to the constant prediction (0, 0): 1, 0, 0.5
    per_sample = [-se / (2 * sigma**2) - math.log(2 * math.pi * sigma**2) for se in (1, 0, 0.5)]
    raw = {"normalise": False}
    mix = _with_models(MLPEnvMixture(1, 2, sigma=sigma, likelihood="sum", **raw),
                       Constant([0.0, 0.0]), Constant([1.0, 0.0]))  # fmt: skip
    assert mix.log_likelihood(x, y)[0].item() == pytest.approx(sum(per_sample))
    mean = _with_models(
        MLPEnvMixture(1, 2, sigma=sigma, likelihood="mean", temperature=2.0, **raw),
        Constant([0.0, 0.0]),
    )
    assert mean.log_likelihood(x, y)[0].item() == pytest.approx(2.0 * sum(per_sample) / 3)
    # "episode": the mean over each episode's samples, summed over episodes
    episode = _with_models(MLPEnvMixture(1, 2, sigma=sigma, likelihood="episode", **raw),
                           Constant([0.0, 0.0]))  # fmt: skip
    got = episode.log_likelihood(x, y, torch.tensor([0, 0, 7]))[0].item()
    assert got == pytest.approx((per_sample[0] + per_sample[1]) / 2 + per_sample[2])


def test_batches_are_checked_and_cast():
    mix = _with_models(MLPEnvMixture(3, 2), Constant([0.0, 0.0]))
    with pytest.raises(ValueError, match="in_dim=3"):
        mix.log_likelihood(torch.zeros(4, 2), torch.zeros(4, 2))
    with pytest.raises(ValueError, match="out_dim=2"):
        mix.log_likelihood(torch.zeros(4, 3), torch.zeros(4, 1))
    with pytest.raises(TypeError, match="floating-point"):
        mix.log_likelihood(torch.zeros(4, 3, dtype=torch.long), torch.zeros(4, 2))
    with pytest.raises(ValueError, match="4 and 5 samples"):
        mix.log_likelihood(torch.zeros(4, 3), torch.zeros(5, 2))
    as64 = mix.log_likelihood(torch.zeros(4, 3, dtype=torch.float64), torch.ones(4, 2).double())
    assert torch.equal(as64, mix.log_likelihood(torch.zeros(4, 3), torch.ones(4, 2)))


def test_score_changes_nothing():
    mix = MLPEnvMixture(2, 1, hidden=(16,), generator=torch.Generator().manual_seed(0), **PAPER)
    with pytest.raises(ValueError, match="no cluster yet"):
        mix.score(*_data(0.0)[:2])
    mix.infer(*_data(0.0))
    before = {k: v.clone() for k, v in mix.state_dict().items() if isinstance(v, torch.Tensor)}
    result = mix.score(*_data(3.0, seed=4))
    assert result.cluster == 0 and result.posterior == [1.0]
    after = mix.state_dict()
    assert all(torch.equal(v, after[k]) for k, v in before.items())


def test_posterior_by_hand_and_in_log_space():
    mix = MLPEnvMixture(1, 1)
    log_lik = torch.tensor([-1000.0, -1001.0])
    log_prior = torch.log(torch.tensor([0.25, 0.75]))
    post = mix.posterior(log_lik, log_prior)
    # 0.25 e^{-1000} : 0.75 e^{-1001}, finite although both densities underflow
    expected = 0.25 / (0.25 + 0.75 * math.exp(-1))
    assert post.tolist() == pytest.approx([expected, 1 - expected])


def test_window_builder_on_a_hand_made_episode():
    obs = torch.arange(10.0).view(2, 5, 1)  # row 0: 0..4, row 1: 5..9
    act = -obs
    nxt = obs + 0.5
    rew = obs * 10
    mask = torch.tensor([[True] * 5, [True, True, True, False, False]])
    batch = TensorDict(
        {"observation": obs, "action": act, "next": {"observation": nxt, "reward": rew},
         "collector": {"mask": mask}},
        batch_size=[2, 5],
    )  # fmt: skip
    x, y, ep = build_windows(batch, "g1", 2)
    # row 0 gives 4 windows, row 1 (3 valid steps) gives 2; none crosses an episode's end
    assert ep.tolist() == [0, 0, 0, 0, 1, 1]
    assert x[0].tolist() == [0.0, -0.0, 1.0, -1.0]  # [s_0, a_0, s_1, a_1]
    assert x[-1].tolist() == [6.0, -6.0, 7.0, -7.0]
    assert y[0].tolist() == [0.0, 10.0]
    _, y2, _ = build_windows(batch, "g2", 2, state_change=False)
    assert y2[0].tolist() == [0.5, 1.5]
    _, y3, _ = build_windows(batch, "g3", 2, state_change=False)
    assert y3[0].tolist() == [0.0, 0.5, 10.0, 1.5]  # [r_0, s'_0, r_1, s'_1]
    # the default: the change of state s' - s, here 0.5 at every step
    _, y2, _ = build_windows(batch, "g2", 2)
    assert y2[0].tolist() == [0.5, 0.5]
    _, y3, _ = build_windows(batch, "g3", 2)
    assert y3[0].tolist() == [0.0, 0.5, 10.0, 0.5]


def _data(offset: float, n: int = 256, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 2, generator=g)
    y = x.sum(-1, keepdim=True) + offset
    return x, y, torch.arange(n) // 32


def test_em_expands_for_new_data_and_retrieves_old_clusters():
    mix = MLPEnvMixture(
        2, 1, hidden=(32,), model_lr=0.01, model_epochs=5, candidate_fit_epochs=5,
        generator=torch.Generator().manual_seed(0), **PAPER,
    )  # fmt: skip
    first = mix.infer(*_data(0.0, seed=0))
    assert first.expanded and first.cluster == 0 and mix.num_clusters == 1
    second = mix.infer(*_data(3.0, seed=1))
    assert second.expanded and second.cluster == 1
    back = mix.infer(*_data(0.0, seed=2))
    assert not back.expanded and back.cluster == 0 and mix.num_clusters == 2
    assert sum(back.posterior) == pytest.approx(1.0)
    assert mix.prior.periods_seen == 3


def test_mixture_state_round_trip():
    gen = torch.Generator().manual_seed(0)
    mix = MLPEnvMixture(2, 1, hidden=(16,), generator=gen, **PAPER)
    mix.infer(*_data(0.0))
    mix.infer(*_data(3.0, seed=1))
    other = MLPEnvMixture(2, 1, hidden=(16,), **PAPER)
    other.load_state_dict(mix.state_dict())

    x, y, _ = _data(1.0, seed=5)
    assert other.num_clusters == mix.num_clusters
    assert torch.equal(other.log_likelihood(x, y), mix.log_likelihood(x, y))
    assert torch.equal(other.prior.log_prior(), mix.prior.log_prior())
