"""The conjugate mixture: its evidence against closed forms, its online updates, its clusters."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from sklearn.metrics import adjusted_rand_score

from llirl.mixture import ConjugateEnvMixture
from llirl.mixture.conjugate import LENGTHSCALES, PRIOR_PRECISIONS


def _linear_mixture(**kwargs) -> ConjugateEnvMixture:
    """Features [1, x] only, raw units: small enough to check by hand."""
    kwargs = {"num_features": 0, "normalise": False, "lengthscale": 1.0,
              "prior_precision": 0.5, "min_sigma": 0.3, **kwargs}  # fmt: skip
    return ConjugateEnvMixture(1, 1, **kwargs)


def _student_t_log_density(phi: torch.Tensor, y: torch.Tensor, alpha: float, b0: float) -> float:
    """``log p(y)`` of Bayesian linear regression with ``w ~ N(0, s2/alpha)``, ``s2 ~ IG(1, b0)``:
    a multivariate Student-t with 2 degrees of freedom, scale ``(b0) (I + Phi Phi^T / alpha)``."""
    n = y.shape[0]
    cov = torch.eye(n, dtype=torch.float64) + phi @ phi.T / alpha
    a0 = 1.0
    quad = float(y @ torch.linalg.solve(cov, y))
    normaliser = math.lgamma(a0 + n / 2) - math.lgamma(a0) - n / 2 * math.log(2 * math.pi * b0)
    return (
        normaliser - 0.5 * float(torch.logdet(cov)) - (a0 + n / 2) * math.log(1 + quad / (2 * b0))
    )


def test_log_marginal_is_the_student_t_density():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(7, 1, generator=g, dtype=torch.float64)
    y = 2 * x[:, 0] - 1 + 0.1 * torch.randn(7, generator=g, dtype=torch.float64)
    mix = _linear_mixture()
    stats = mix._statistics(x.float(), y.float().unsqueeze(-1))
    phi = torch.cat([torch.ones(7, 1, dtype=torch.float64), x.float().double()], -1)
    expected = _student_t_log_density(phi, y.float().double(), 0.5, 0.3**2)
    assert float(mix.log_marginal(*stats)) == pytest.approx(expected, rel=1e-9)


def test_predictive_is_a_ratio_of_evidences():
    """log p(D1) + log p(D2 | D1) = log p(D1, D2): the cluster's online update is exact."""
    g = torch.Generator().manual_seed(1)
    x1, x2 = torch.rand(20, 1, generator=g), torch.rand(30, 1, generator=g)
    y1, y2 = 3 * x1 + 0.05 * torch.randn(20, 1, generator=g), 3 * x2 + 1.0
    mix = _linear_mixture(zeta=0.0, likelihood="sum")
    first = mix.infer(x1, y1)
    predictive = mix.log_likelihood(x2, y2)
    both = mix.log_marginal(*mix._statistics(torch.cat([x1, x2]), torch.cat([y1, y2])))
    assert first.log_likelihood[0] + float(predictive[0]) == pytest.approx(float(both), rel=1e-9)


def test_likelihood_units():
    g = torch.Generator().manual_seed(2)
    x, y = torch.rand(40, 1, generator=g), torch.rand(40, 1, generator=g)
    episodes = torch.arange(40) // 10  # 4 episodes
    total = _linear_mixture(likelihood="sum").infer(x, y).log_likelihood[0]
    per_episode = _linear_mixture(likelihood="episode").infer(x, y, episodes).log_likelihood[0]
    mean = _linear_mixture(likelihood="mean", temperature=3.0).infer(x, y).log_likelihood[0]
    assert per_episode == pytest.approx(total * 4 / 40)
    assert mean == pytest.approx(total * 3 / 40)


def _task_data(slope: float, seed: int, n: int = 200) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 2, generator=g) * 2 - 1
    y = torch.sin(3 * x[:, :1]) * slope + x[:, 1:] + 0.02 * torch.randn(n, 1, generator=g)
    return x, y, torch.arange(n) // 20


def test_recurring_tasks_are_found_and_zeta_sets_the_number():
    truth = [0, 1, 2, 0, 1, 2, 2, 0, 1, 1]
    slopes = [1.0, -1.0, 0.3]
    counts = []
    for zeta in (0.0, 1e-9, math.inf):
        mix = ConjugateEnvMixture(2, 1, zeta=zeta, generator=torch.Generator().manual_seed(0))
        found = [mix.infer(*_task_data(slopes[k], seed=t)).cluster for t, k in enumerate(truth)]
        counts.append(mix.num_clusters)
        if zeta == 1e-9:
            assert adjusted_rand_score(truth, found) == 1.0, found
    assert counts == [1, 3, len(truth)]


def test_score_changes_nothing_and_state_round_trips():
    mix = ConjugateEnvMixture(2, 1, generator=torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="no cluster yet"):
        mix.score(*_task_data(1.0, 0)[:2])
    for t, slope in enumerate((1.0, -1.0, 1.0)):
        mix.infer(*_task_data(slope, seed=t))
    state = {k: v.clone() for k, v in mix.state_dict().items() if isinstance(v, torch.Tensor)}
    result = mix.score(*_task_data(-1.0, seed=9))
    assert result.cluster == 1 and sum(result.posterior) == pytest.approx(1.0)
    assert all(torch.equal(v, mix.state_dict()[k]) for k, v in state.items())
    other = ConjugateEnvMixture(2, 1, generator=torch.Generator().manual_seed(5))
    other.load_state_dict(mix.state_dict())
    batch = _task_data(0.3, seed=11)
    assert torch.equal(other.log_likelihood(*batch), mix.log_likelihood(*batch))
    assert other.prior_precision == mix.prior_precision
    assert float(other.features.lengthscale) in LENGTHSCALES
    assert other.prior_precision in PRIOR_PRECISIONS


def test_the_first_period_chooses_the_hyperparameters_by_evidence():
    x, y, ep = _task_data(1.0, seed=0)
    mix = ConjugateEnvMixture(2, 1, generator=torch.Generator().manual_seed(0))
    mix.infer(x, y, ep)
    chosen = mix.log_marginal(*mix._statistics(x, y))
    for lengthscale in LENGTHSCALES:
        for precision in PRIOR_PRECISIONS:
            probe = ConjugateEnvMixture(2, 1, lengthscale=lengthscale, prior_precision=precision,
                                        generator=torch.Generator().manual_seed(0))  # fmt: skip
            probe.x_norm.fit(x), probe.y_norm.fit(y)
            assert float(probe.log_marginal(*probe._statistics(x, y))) <= float(chosen) + 1e-9
    fixed = ConjugateEnvMixture(2, 1, lengthscale=0.7, prior_precision=3.0)
    fixed.infer(x, y, ep)
    assert float(fixed.features.lengthscale) == 0.7 and fixed.prior_precision == 3.0


@pytest.mark.parametrize(
    "x, y, error, match",
    [
        (torch.zeros(4, 3), torch.zeros(4, 1), ValueError, "in_dim=2"),
        (torch.zeros(4, 2), torch.zeros(4, 2), ValueError, "out_dim=1"),
        (torch.zeros(4, 2, dtype=torch.int64), torch.zeros(4, 1), TypeError, "floating-point"),
        (torch.zeros(0, 2), torch.zeros(0, 1), ValueError, "no samples"),
        (np.zeros((4, 2)), torch.zeros(4, 1), TypeError, "torch.Tensor"),
    ],
)
def test_bad_batches_are_refused_by_name(x, y, error, match):
    with pytest.raises(error, match=match):
        ConjugateEnvMixture(2, 1).infer(x, y)


def test_other_float_dtypes_are_cast():
    x, y, ep = _task_data(1.0, seed=0)
    a = ConjugateEnvMixture(2, 1).infer(x.double(), y.double(), ep)
    b = ConjugateEnvMixture(2, 1).infer(x, y, ep)
    assert a.log_likelihood == b.log_likelihood


#: Three Type II layouts, each with a puddle across the start-goal diagonal.
_LAYOUTS = (
    ((-0.2, -0.2), (0.3, -0.3), (-0.3, 0.3)),
    ((0.1, 0.1), (0.35, -0.1), (-0.1, 0.4)),
    ((0.3, 0.3), (-0.3, 0.1), (0.1, -0.35)),
)


def _directed_episodes(layout: int, generator: torch.Generator, m: int = 16) -> tuple:
    """``(X, Y, episode)`` for ``g2`` from ``m`` episodes of a fixed explorer heading for the
    goal with Gaussian noise (std 0.05) on the navigation Type II dynamics."""
    from llirl.envs.navigation import navigation_step

    centres = torch.tensor(_LAYOUTS[layout]).expand(m, 3, 2)
    goal = torch.tensor([0.5, 0.5]).expand(m, 2)
    position = torch.tensor([-0.5, -0.5]).expand(m, 2).clone()
    alive = torch.ones(m, dtype=torch.bool)
    xs, ys, eps = [], [], []
    for _ in range(100):
        heading = (goal - position) / (goal - position).norm(dim=-1, keepdim=True).clamp_min(1e-6)
        action = (0.1 * heading + 0.05 * torch.randn(m, 2, generator=generator)).clamp(-0.1, 0.1)
        moved, _, done, _ = navigation_step(position, action, goal, centres)
        xs.append(torch.cat([position, action], -1)[alive])
        ys.append(moved[alive])
        eps.append(torch.arange(m)[alive])
        alive, position = alive & ~done, moved
    return torch.cat(xs), torch.cat(ys), torch.cat(eps)


@pytest.mark.parametrize("seed", [0, 1])
def test_puddle_layouts_are_told_apart_when_the_explorer_meets_them(seed):
    """Type II layouts differ only where the agent is blocked. An explorer that heads for the
    goal is blocked on a large share of its steps, at places that depend on the layout, and the
    same explorer in every period makes the periods' data comparable: counted per sample, the
    evidence then recovers the layouts exactly (the real runs lack such an explorer: uniform
    actions rarely meet a puddle, and the learner's policy moves from period to period)."""
    truth = [0, 1, 2, 0, 1, 2, 2, 0, 1]
    g = torch.Generator().manual_seed(seed)
    mix = ConjugateEnvMixture(4, 2, likelihood="sum", generator=torch.Generator().manual_seed(seed))
    found = [mix.infer(*_directed_episodes(k, g)).cluster for k in truth]
    assert adjusted_rand_score(truth, found) == 1.0, found
    assert mix.num_clusters == 3
