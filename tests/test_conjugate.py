"""The conjugate mixture: its evidence against closed forms, its online updates, its clusters."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from sklearn.metrics import adjusted_rand_score

from llirl.mixture import EnvModelMixture
from llirl.mixture.regression import LENGTHSCALES, PRIOR_PRECISIONS, posterior, sums


def _stats(mix: EnvModelMixture, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The unweighted statistics of a batch under ``mix``'s normalisation and features."""
    return sums(*mix._design(x, y))


def _linear_mixture(**kwargs) -> EnvModelMixture:
    """Features [1, x] only, raw units, Gaussian noise: small enough to check by hand."""
    kwargs = {"num_features": 0, "normalise": False, "lengthscale": 1.0, "noise_dof": None,
              "prior_precision": 0.5, "min_sigma": 0.3, "resolution": 0.0, **kwargs}  # fmt: skip
    return EnvModelMixture(1, 1, **kwargs)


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
    stats = _stats(mix, x.float(), y.float().unsqueeze(-1))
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
    both = mix.log_marginal(*_stats(mix, torch.cat([x1, x2]), torch.cat([y1, y2])))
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
        mix = EnvModelMixture(2, 1, zeta=zeta, generator=torch.Generator().manual_seed(0))
        found = [mix.infer(*_task_data(slopes[k], seed=t)).cluster for t, k in enumerate(truth)]
        counts.append(mix.num_clusters)
        if zeta == 1e-9:
            assert adjusted_rand_score(truth, found) == 1.0, found
    assert counts == [1, 3, len(truth)]


def test_score_changes_nothing_and_state_round_trips():
    mix = EnvModelMixture(2, 1, generator=torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="no cluster yet"):
        mix.score(*_task_data(1.0, 0)[:2])
    for t, slope in enumerate((1.0, -1.0, 1.0)):
        mix.infer(*_task_data(slope, seed=t))
    state = {k: v.clone() for k, v in mix.state_dict().items() if isinstance(v, torch.Tensor)}
    result = mix.score(*_task_data(-1.0, seed=9))
    assert result.cluster == 1 and sum(result.posterior) == pytest.approx(1.0)
    assert all(torch.equal(v, mix.state_dict()[k]) for k, v in state.items())
    other = EnvModelMixture(2, 1, generator=torch.Generator().manual_seed(5))
    other.load_state_dict(mix.state_dict())
    batch = _task_data(0.3, seed=11)
    assert torch.equal(other.log_likelihood(*batch), mix.log_likelihood(*batch))
    assert other.prior_precision == mix.prior_precision
    assert float(other.features.lengthscale) in LENGTHSCALES
    assert other.prior_precision in PRIOR_PRECISIONS


def test_the_work_buffers_are_not_state_and_a_loaded_mixture_goes_on_alike():
    """The Gram matrices live in a store with spare room and the joint statistics in a work
    buffer kept between periods: neither is saved, the saved ``gram`` holds its clusters only,
    and a mixture loaded mid-run infers the next periods as the one that went on."""
    mix = EnvModelMixture(2, 1, zeta=1.0, generator=torch.Generator().manual_seed(0))
    for t, slope in enumerate((1.0, -1.0, 3.0, -3.0)):
        mix.infer(*_task_data(slope, seed=t))
    assert mix.num_clusters >= 3 and mix.gram_store.shape[0] >= mix.num_clusters
    state = mix.state_dict()
    assert "gram_store" not in state and "joint_work" not in state
    gram = state["gram"]
    assert gram.untyped_storage().nbytes() == gram.numel() * gram.element_size()
    other = EnvModelMixture(2, 1, zeta=1.0, generator=torch.Generator().manual_seed(5))
    other.load_state_dict(state)
    for t, slope in enumerate((5.0, 1.0, -5.0)):  # two new clusters, one revisit
        a, b = mix.infer(*_task_data(slope, seed=20 + t)), other.infer(*_task_data(slope, 20 + t))
        assert a.as_dict() == b.as_dict()
    assert all(torch.equal(v, other.state_dict()[k]) for k, v in mix.state_dict().items()
               if isinstance(v, torch.Tensor))  # fmt: skip


def test_posterior_is_the_ridge_solution_and_its_scratch_form_the_same():
    """The posterior-mean weights solve ``(alpha I + G) m = C`` and the noise variance is
    ``b_n / a_n`` by hand; with ``scratch`` the same numbers come out of the caller's buffer."""
    g = torch.Generator().manual_seed(5)
    phi = torch.randn(3, 30, 4, generator=g, dtype=torch.float64)  # three batches at once
    y = torch.randn(3, 30, 2, generator=g, dtype=torch.float64)
    n = torch.full((3,), 30.0, dtype=torch.float64)
    gram, cross = phi.transpose(-1, -2) @ phi, phi.transpose(-1, -2) @ y
    square = (y * y).sum(-2)
    alpha, min_sigma = 0.3, 0.2
    value, mean, variance = posterior(n, gram, cross, square, alpha, min_sigma)
    by_hand = torch.linalg.solve(gram + alpha * torch.eye(4, dtype=torch.float64), cross)
    assert torch.allclose(mean, by_hand, atol=1e-12)
    b_n = min_sigma**2 + 0.5 * (square - (cross * by_hand).sum(-2))
    assert torch.allclose(variance, b_n / (1.0 + 15.0), atol=1e-12)
    buffer = gram.clone()
    again = posterior(n, buffer, cross, square, alpha, min_sigma, scratch=True)
    assert all(torch.equal(a, b) for a, b in zip(again, (value, mean, variance), strict=True))
    assert not torch.equal(buffer, gram)  # it holds the factor now


def test_the_first_period_chooses_the_hyperparameters_by_evidence():
    x, y, ep = _task_data(1.0, seed=0)
    mix = EnvModelMixture(2, 1, generator=torch.Generator().manual_seed(0))
    mix.infer(x, y, ep)
    chosen = mix.log_marginal(*_stats(mix, x, y))
    for lengthscale in LENGTHSCALES:
        for precision in PRIOR_PRECISIONS:
            probe = EnvModelMixture(2, 1, lengthscale=lengthscale, prior_precision=precision,
                                        generator=torch.Generator().manual_seed(0))  # fmt: skip
            probe.x_norm.fit(x), probe.y_norm.fit(y)
            assert float(probe.log_marginal(*_stats(probe, x, y))) <= float(chosen) + 1e-9
    fixed = EnvModelMixture(2, 1, lengthscale=0.7, prior_precision=3.0)
    fixed.infer(x, y, ep)
    assert float(fixed.features.lengthscale) == 0.7 and fixed.prior_precision == 3.0


def test_settings_say_what_was_given_and_what_the_first_period_chose():
    """``settings()``: the empirical-Bayes choices are ``None`` until the first period makes
    them, then the chosen grid values; given values from the start; ``target_std`` is the first
    period's standard deviation of the targets; infinite degrees of freedom read ``None``."""
    x, y, ep = _task_data(1.0, seed=0)
    mix = EnvModelMixture(2, 1, zeta=0.5, target_spread=2.0, noise_dof=math.inf,
                          generator=torch.Generator().manual_seed(0))  # fmt: skip
    before = mix.settings()
    assert before["lengthscale"] is None and before["prior_precision"] is None
    assert before["target_std"] is None and before["noise_dof"] is None
    assert before["zeta"] == 0.5 and before["target_spread"] == 2.0
    mix.infer(x, y, ep)
    after = mix.settings()
    assert after["lengthscale"] in LENGTHSCALES and after["prior_precision"] in PRIOR_PRECISIONS
    assert after["lengthscale"] == float(mix.features.lengthscale)
    assert after["target_std"] == pytest.approx([float(y.double().std(correction=0))], rel=1e-5)
    assert after["resolution"] == after["effective_resolution"] == 0.15
    fixed = EnvModelMixture(2, 1, lengthscale=0.7, prior_precision=3.0, normalise=False)
    assert fixed.settings()["lengthscale"] == 0.7 and fixed.settings()["prior_precision"] == 3.0
    fixed.infer(x, y, ep)
    assert fixed.settings()["target_std"] is None  # raw units: no scale taken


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
        EnvModelMixture(2, 1).infer(x, y)


def test_other_float_dtypes_are_cast():
    x, y, ep = _task_data(1.0, seed=0)
    a = EnvModelMixture(2, 1).infer(x.double(), y.double(), ep)
    b = EnvModelMixture(2, 1).infer(x, y, ep)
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
        ys.append((moved - position)[alive])  # the change of state, as the windows give it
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
    mix = EnvModelMixture(4, 2, likelihood="sum", generator=torch.Generator().manual_seed(seed))
    found = [mix.infer(*_directed_episodes(k, g)).cluster for k in truth]
    assert adjusted_rand_score(truth, found) == 1.0, found
    assert mix.num_clusters == 3


def _mountain_car(power: float, steps: int, generator: torch.Generator) -> tuple:
    """``(X, Y)`` for ``g2`` (the change of state) from ``steps`` uniform-action steps of
    gymnasium's MountainCarContinuous dynamics (engine ``power``), restarted at the goal: a
    deterministic env with a wall that zeroes the velocity and a clipped state, the non-smooth
    steps of a real env."""
    position = -0.6 + 0.2 * torch.rand((), generator=generator)
    velocity = torch.zeros(())
    xs, ys = [], []
    for _ in range(steps):
        action = torch.rand((), generator=generator) * 2 - 1
        new_velocity = (velocity + action * power - 0.0025 * torch.cos(3 * position)).clamp(
            -0.07, 0.07
        )
        new_position = (position + new_velocity).clamp(-1.2, 0.6)
        if new_position <= -1.2 and new_velocity < 0:
            new_velocity = torch.zeros(())
        xs.append(torch.stack([position, velocity, action]))
        ys.append(torch.stack([new_position - position, new_velocity - velocity]))
        position, velocity = new_position, new_velocity
        if position >= 0.45:  # the goal: a new episode from the start region
            position, velocity = -0.6 + 0.2 * torch.rand((), generator=generator), torch.zeros(())
    return torch.stack(xs), torch.stack(ys)


_POWERS = (0.0015, 0.0030, 0.0045)
_CAR_TRUTH = [0, 1, 2, 1, 0, 2, 1]


@pytest.mark.parametrize("seed", [0, 1])
def test_long_episodes_of_a_stock_env_cluster_and_the_cut_does_not_matter(seed):
    """MountainCar's engine power, one 1000-step exploration episode a period (the env's own
    length): per-episode units saw one unit of evidence a period and Gaussian noise took the
    wall's steps for noise, so one cluster was found. With the defaults (effective sample size,
    Student-t noise) the powers are found, and the same transitions labelled as 10 episodes of
    100 give the same decisions."""
    g = torch.Generator().manual_seed(seed)
    data = [_mountain_car(_POWERS[k], 1000, g) for k in _CAR_TRUTH]
    decisions = []
    for episodes in (torch.zeros(1000, dtype=torch.long), torch.arange(1000) // 100):
        mix = EnvModelMixture(3, 2, generator=torch.Generator().manual_seed(seed))
        decisions.append([mix.infer(x, y, episodes).cluster for x, y in data])
    assert decisions[0] == decisions[1]
    assert adjusted_rand_score(_CAR_TRUTH, decisions[0]) == 1.0, decisions[0]
    gaussian = EnvModelMixture(3, 2, likelihood="episode", noise_dof=None, zeta=1e-9,
                               resolution=0.0,
                               generator=torch.Generator().manual_seed(seed))  # fmt: skip
    # the earlier default, on the next states its models predicted
    assert {gaussian.infer(x, y + x[:, :2]).cluster for x, y in data} == {0}


def test_student_t_noise_gives_a_step_no_model_fits_almost_no_weight():
    g = torch.Generator().manual_seed(3)
    x = torch.rand(400, 1, generator=g) * 2 - 1
    clean = 2 * x + 0.01 * torch.randn(400, 1, generator=g)
    y = clean.clone()
    y[::100] += 5.0  # four steps a smooth model cannot fit (a wall)
    robust = _linear_mixture(noise_dof=4.0, min_sigma=0.01)  # the hand-checkable model, robust
    phi, yn = robust._design(x, y)
    weight = robust._robust_weights(phi, yn)
    assert weight is not None and float(weight[::100].max()) < 1e-3
    assert float(weight[1:100].min()) > 0.5
    noise = []
    for mixture, targets in ((robust, y), (_linear_mixture(min_sigma=0.01), clean),
                             (_linear_mixture(min_sigma=0.01, noise_dof=None), y)):  # fmt: skip
        mixture.infer(x, targets)
        noise.append(float(mixture.noise_std()[0]))
    # the Student-t noise estimate is the clean data's; the Gaussian one is inflated
    assert noise[0] == pytest.approx(noise[1], rel=0.1) and noise[2] > 3 * noise[1]


def test_absorb_adds_to_one_cluster_without_counting_a_period():
    mix = EnvModelMixture(2, 1, generator=torch.Generator().manual_seed(0))
    for t, slope in enumerate((1.0, -1.0)):
        mix.infer(*_task_data(slope, seed=t))
    counts, prior = mix.count.clone(), mix.prior.log_prior().clone()
    x, y, _ = _task_data(-1.0, seed=5, n=50)
    mix.absorb(x, y, 1)
    assert mix.count.tolist() == [counts[0].item(), counts[1].item() + 50]
    assert torch.equal(mix.prior.log_prior(), prior)
    with pytest.raises(ValueError, match="cluster must be in"):
        mix.absorb(x, y, 2)


def test_effective_samples_count_a_repeated_step_once():
    """``likelihood="ess"``: independent samples count about as in ``"sum"``; every step
    recorded twice in a row (the same information, twice the samples) counts about once."""
    first = _task_data(1.0, seed=0, n=400)
    second = _task_data(-1.0, seed=1, n=400)

    def evidence(likelihood: str, repeat: int) -> float:
        mix = EnvModelMixture(
            2,
            1,
            likelihood=likelihood,
            lengthscale=0.5,
            prior_precision=0.1,
            generator=torch.Generator().manual_seed(0),
        )
        mix.infer(*first)  # fmt: skip
        x, y, _ = second
        x, y = x.repeat_interleave(repeat, 0), y.repeat_interleave(repeat, 0)
        result = mix.infer(x, y, torch.zeros(x.shape[0], dtype=torch.long))
        assert result.integrated_time is not None or likelihood != "ess"
        return result.log_likelihood[0] - result.log_likelihood[1]  # old cluster against new

    assert evidence("ess", 1) == pytest.approx(evidence("sum", 1), rel=0.25)
    assert evidence("ess", 2) == pytest.approx(evidence("ess", 1), rel=0.25)
    assert evidence("sum", 2) == pytest.approx(2 * evidence("sum", 1), rel=0.25)


# ------------------------------------------------------------------------------ resolution
def _offset_batch(offset: float, n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``y = 2 x - 1 + offset`` on ``n`` inputs uniform in [0, 1], noise std 0.01."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 1, generator=g)
    return x, 2 * x - 1 + offset + 0.01 * torch.randn(n, 1, generator=g)


def test_distance_is_the_rms_difference_of_the_fits_over_the_explored_inputs():
    """Linear features, raw units, a flat prior: the two fits are the least-squares lines, and
    the distance is the RMS of their difference, by hand, over each period's own inputs, the
    smaller of the two."""
    mix = _linear_mixture(prior_precision=1e-9, resolution=0.1, zeta=0.0)
    x1, y1 = _offset_batch(0.0, 50, 0)
    mix.infer(x1, y1)
    g = torch.Generator().manual_seed(1)
    x2 = 0.5 + 0.5 * torch.rand(40, 1, generator=g)  # explored elsewhere: [0.5, 1]
    y2 = 3 * x2 - 1.2 + 0.01 * torch.randn(40, 1, generator=g)
    phi2, yn2 = mix._design(x2, y2)
    stats = sums(phi2, yn2)
    _, own_mean, _ = mix._posterior(*stats)
    line = lambda w, x: w[0, 0] + w[1, 0] * x.double()  # noqa: E731
    by_hand = [
        float((line(mix.fit_mean[0], x) - line(own_mean, x)).pow(2).mean().sqrt()) for x in (x1, x2)
    ]
    assert float(mix.fit_distance(stats[1], own_mean)[0]) == pytest.approx(min(by_hand), rel=1e-6)


def _joint_distance(mix: EnvModelMixture, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """The mixture's joint distance of a batch from each cluster (unweighted statistics)."""
    phi, yn = mix._design(x, y)
    stats = sums(phi, yn)
    _, own_mean, _ = mix._posterior(*stats)
    keep = mix._candidates(mix.fit_distance(stats[1], own_mean))
    _, joint_mean = mix._joint(stats, keep)
    return mix.joint_distance(stats, own_mean, joint_mean, keep)


def test_joint_distance_is_the_common_fits_excess_error_by_hand():
    """Linear features, raw units, a flat prior: the common fit is the least-squares line of
    both batches, and the distance is ``sqrt((e_p + e_c) (1 / n_p + 1 / n_c))`` with ``e`` each
    batch's summed squared difference between the common line and its own."""
    mix = _linear_mixture(prior_precision=1e-9, resolution=0.1, zeta=0.0)
    x1, y1 = _offset_batch(0.0, 50, 0)
    mix.infer(x1, y1)
    g = torch.Generator().manual_seed(1)
    x2 = 0.5 + 0.5 * torch.rand(40, 1, generator=g)
    y2 = 3 * x2 - 1.2 + 0.01 * torch.randn(40, 1, generator=g)

    def line(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        design = torch.cat([torch.ones_like(x), x], 1).double()
        return torch.linalg.lstsq(design, y.double()).solution

    common, own1, own2 = line(torch.cat([x1, x2]), torch.cat([y1, y2])), line(x1, y1), line(x2, y2)
    at = lambda w, x: w[0, 0] + w[1, 0] * x.double()  # noqa: E731
    e1 = (at(common, x1) - at(own1, x1)).pow(2).sum()
    e2 = (at(common, x2) - at(own2, x2)).pow(2).sum()
    by_hand = float(((e1 + e2) * (1 / 50 + 1 / 40)).sqrt())
    assert float(_joint_distance(mix, x2, y2)[0]) == pytest.approx(by_hand, rel=1e-5)


@pytest.mark.parametrize("sizes", [(30, 3000), (3000, 30), (400, 400)])
def test_joint_distance_of_two_functions_a_constant_apart_is_the_constant(sizes):
    """Whatever the two sample sizes, ``y = 2x - 1`` and ``y = 2x - 1 + 0.1`` lie 0.1 apart."""
    mix = _linear_mixture(prior_precision=1e-9, resolution=0.1, zeta=0.0)
    mix.infer(*_offset_batch(0.0, sizes[0], 0))
    d = float(_joint_distance(mix, *_offset_batch(0.1, sizes[1], 1))[0])
    assert d == pytest.approx(0.1, abs=0.003)


def test_one_environment_explored_in_two_places_is_near_by_the_joint_distance():
    """``y = sin(3x)`` explored on [-1, 0] then on [0, 1]: each fit extrapolates where the other
    has data, so the fits lie far apart; one model fits both, so the joint distance is small,
    and the revisit joins at a resolution that the fits' distance would have split."""
    kwargs = {"num_features": 64, "lengthscale": 0.5, "prior_precision": 1e-2, "resolution": 0.15}
    joint = EnvModelMixture(1, 1, **kwargs, generator=torch.Generator().manual_seed(0))
    fits = EnvModelMixture(
        1, 1, **kwargs, distance="fits", generator=torch.Generator().manual_seed(0)
    )
    g = torch.Generator().manual_seed(3)
    x1, x2 = -torch.rand(400, 1, generator=g), torch.rand(400, 1, generator=g)
    y1, y2 = torch.sin(3 * x1), torch.sin(3 * x2)
    for mix in (joint, fits):
        mix.infer(x1, y1)
    phi, yn = fits._design(x2, y2)
    stats = sums(phi, yn)
    _, own_mean, _ = fits._posterior(*stats)
    assert float(fits.fit_distance(stats[1], own_mean)[0]) > 0.15
    assert float(_joint_distance(joint, x2, y2)[0]) < 0.05
    assert joint.infer(x2, y2).cluster == 0 and joint.num_clusters == 1
    assert fits.infer(x2, y2).expanded and fits.num_clusters == 2


def _rff_mixture(**kwargs) -> EnvModelMixture:
    # Gaussian noise: every sample weighs one
    kwargs = {"num_features": 64, "lengthscale": 0.5, "prior_precision": 1e-2, "noise_dof": None,
              **kwargs}  # fmt: skip
    return EnvModelMixture(1, 1, generator=torch.Generator().manual_seed(0), **kwargs)


def test_overlap_is_the_cosine_of_the_mean_features_by_hand():
    """The cosine of the two explorations' mean random features, by hand: 1 for a second
    sample of the same inputs (to sampling error), near 0 for inputs far from the cluster's,
    in between for inputs that share half of their range."""
    mix = _rff_mixture()
    g = torch.Generator().manual_seed(3)
    x1 = -torch.rand(400, 1, generator=g)
    mix.infer(x1, torch.sin(3 * x1))

    def overlap(x: torch.Tensor) -> float:
        return float(mix.overlap(_stats(mix, x, torch.sin(3 * x))[1])[0])

    def by_hand(x: torch.Tensor) -> float:
        waves = lambda z: mix._design(z, z)[0][:, 2:].mean(0)  # noqa: E731  [1, z, waves]
        a, b = waves(x1), waves(x)
        return float((a @ b / (a.norm() * b.norm())).clamp(0.01, 1.0))

    same, half, far = (-torch.rand(400, 1, generator=g), torch.rand(400, 1, generator=g) - 0.5,
                       torch.rand(400, 1, generator=g) + 3.0)  # fmt: skip
    for x in (same, half, far):
        assert overlap(x) == pytest.approx(by_hand(x), rel=1e-9, abs=1e-12)
    assert overlap(same) > 0.99
    assert 0.3 < overlap(half) < 0.95
    assert overlap(far) < 0.2  # 64 random features: the kernel to about 1 / sqrt(64)


def test_shared_distance_is_the_joint_distance_over_the_square_root_of_the_overlap():
    """``distance="shared"`` (the default) reads ``joint / sqrt(overlap)``; where the
    explorations are one, the two rules agree."""
    shared, joint = _rff_mixture(resolution=0.15), _rff_mixture(resolution=0.15, distance="joint")
    assert EnvModelMixture(1, 1).distance_rule == "shared"
    g = torch.Generator().manual_seed(3)
    x1, x2 = -torch.rand(400, 1, generator=g), torch.rand(400, 1, generator=g) - 0.5
    for mix in (shared, joint):
        mix.infer(x1, torch.sin(3 * x1))
    y2 = torch.sin(3 * x2) + 0.05
    share = float(shared.overlap(_stats(shared, x2, y2)[1])[0])
    assert share < 0.95
    expected = float(_joint_distance(joint, x2, y2)[0]) / math.sqrt(share)
    assert shared.infer(x2, y2).distance[0] * 0.15 == pytest.approx(expected, rel=1e-9)
    assert joint.infer(x2, y2).distance[0] * 0.15 == pytest.approx(expected * math.sqrt(share),
                                                                   rel=1e-9)  # fmt: skip


def test_a_difference_explored_in_a_corner_is_read_over_the_inputs_both_share():
    """A cluster explored on [-1, 1] and a period on [-1, -0.8] alone whose function is 0.14
    higher (0.2 of the targets' spread, beyond the resolution 0.15): the joint distance counts
    every cluster sample, most of which lie where the period has none, and reads 0.68 of the
    difference, so the period joins; the shared distance reads it within 10% and opens a
    cluster."""
    shared, joint = _rff_mixture(resolution=0.15), _rff_mixture(resolution=0.15, distance="joint")
    g = torch.Generator().manual_seed(5)
    x1 = torch.rand(400, 1, generator=g) * 2 - 1
    x2 = -1 + 0.2 * torch.rand(100, 1, generator=g)
    for mix in (shared, joint):
        mix.infer(x1, torch.sin(3 * x1))
    truth = 0.14 / float(torch.sin(3 * x1).std())  # normalised by the first period's spread
    y2 = torch.sin(3 * x2) + 0.14
    by_joint, by_shared = joint.infer(x2, y2), shared.infer(x2, y2)
    assert by_joint.distance[0] * 0.15 < 0.75 * truth and by_joint.cluster == 0
    assert by_shared.distance[0] * 0.15 == pytest.approx(truth, rel=0.1)
    assert by_shared.expanded and shared.num_clusters == 2


def test_resolved_log_likelihood_is_the_coarsened_distance():
    """``-k/2 (d / r)^2`` for the cluster, ``-k/2`` for a new one, whatever the samples."""
    from llirl.mixture.conjugate import RESOLUTION_SAMPLES

    mix = _linear_mixture(prior_precision=1e-9, resolution=0.2, zeta=0.0)
    mix.infer(*_offset_batch(0.0, 200, 0))
    x, y = _offset_batch(0.1, 300, 1)
    d = float(_joint_distance(mix, x, y)[0])
    assert d == pytest.approx(0.1, abs=0.005)  # the offset
    expected = -0.5 * RESOLUTION_SAMPLES * (d / 0.2) ** 2
    assert float(mix.log_likelihood(x, y)[0]) == pytest.approx(expected, rel=1e-9)
    assert mix.infer(x, y).log_likelihood[-1] == pytest.approx(-0.5 * RESOLUTION_SAMPLES)


@pytest.mark.parametrize("n", [30, 3000])
def test_a_revisit_within_the_resolution_is_kept_and_a_change_beyond_it_opens_whatever_n(n):
    """The evidence saturates: an offset of half the resolution joins the cluster and one of
    twice opens another, with 30 samples as with 3,000; the exact evidence (``resolution=0``)
    splits the near revisit as soon as the samples pin it."""
    resolved = _linear_mixture(resolution=0.2, prior_precision=1e-3)
    exact = _linear_mixture(resolution=0.0, prior_precision=1e-3, likelihood="sum")
    for mix in (resolved, exact):
        mix.infer(*_offset_batch(0.0, n, 0))
        mix.infer(*_offset_batch(0.1, n, 1))
    assert resolved.num_clusters == 1
    assert exact.num_clusters == (1 if n == 30 else 2)
    resolved.infer(*_offset_batch(0.45, n, 2))
    assert resolved.num_clusters == 2


@pytest.mark.parametrize("normalise", [False, True])
def test_distances_are_in_units_of_the_target_spread_where_one_is_given(normalise):
    """``y = 2x - 1`` and the same 0.1 higher: 0.1 apart in raw units; given
    ``target_spread=0.4`` they lie 0.25 apart whatever the normalisation (normalised targets
    are first scaled back by the first period's std), so at ``resolution=0.2`` the revisit that
    raw units (0.1 apart) or the targets' own spread (0.58: 0.17 apart) keep together opens a
    cluster."""
    by_spread = _linear_mixture(prior_precision=1e-9, resolution=0.2, zeta=1.0,
                                normalise=normalise, target_spread=0.4)  # fmt: skip
    by_targets = _linear_mixture(prior_precision=1e-9, resolution=0.2, zeta=1.0,
                                 normalise=normalise)  # fmt: skip
    first, second = _offset_batch(0.0, 400, 0), _offset_batch(0.1, 400, 1)
    for mix in (by_spread, by_targets):
        mix.infer(*first)
    std = float(first[1].double().std(correction=0)) if normalise else 1.0
    raw = float(_joint_distance(by_targets, *second)[0]) * std  # in the targets' own units
    assert raw == pytest.approx(0.1, abs=0.003)
    assert float(_joint_distance(by_spread, *second)[0]) == pytest.approx(raw / 0.4, rel=1e-6)
    fits = float(
        by_spread.fit_distance(
            _stats(by_spread, *second)[1], by_spread._posterior(*_stats(by_spread, *second))[1]
        )[0]
    )
    assert fits * 0.4 == pytest.approx(raw, rel=0.05)  # the fits' distance too
    assert by_spread.infer(*second).expanded and not by_targets.infer(*second).expanded


def test_target_spread_is_checked():
    with pytest.raises(ValueError, match="target_spread must be finite and > 0"):
        EnvModelMixture(2, 1, target_spread=0.0)
    with pytest.raises(ValueError, match="target_spread must be a value here"):
        EnvModelMixture(2, 1, target_spread="auto")


def test_resolution_is_checked():
    with pytest.raises(ValueError, match="resolution"):
        EnvModelMixture(2, 1, resolution=-0.1)
    with pytest.raises(ValueError, match="resolution_clusters must be >= 0"):
        EnvModelMixture(2, 1, resolution_clusters=-1)


def test_the_resolution_grows_with_the_library_past_resolution_clusters():
    """``r * max(1, L / L0)``: offsets 0, 0.5 and 1 open three clusters at ``r = 0.2`` either
    way; at three clusters the grown resolution is 0.3, so that an offset 0.25 from the last
    joins it (coarsened at 0.3, by hand) where the fixed resolution opens a fourth."""
    from llirl.mixture.conjugate import RESOLUTION_SAMPLES

    fixed = _linear_mixture(resolution=0.2, prior_precision=1e-9)
    grown = _linear_mixture(resolution=0.2, prior_precision=1e-9, resolution_clusters=2)
    assert grown.effective_resolution == 0.2
    for mix in (fixed, grown):
        for i, offset in enumerate((0.0, 0.5, 1.0)):
            mix.infer(*_offset_batch(offset, 200, i))
        assert mix.num_clusters == 3
    assert fixed.effective_resolution == 0.2
    assert grown.effective_resolution == pytest.approx(0.3)
    x, y = _offset_batch(1.25, 200, 3)
    d = float(grown.log_likelihood(x, y)[2])
    assert d == pytest.approx(-0.5 * RESOLUTION_SAMPLES * (0.25 / 0.3) ** 2, rel=0.05)
    assert grown.infer(x, y).cluster == 2 and grown.num_clusters == 3
    assert fixed.infer(x, y).expanded and fixed.num_clusters == 4


def _distinct_periods(num: int, seed: int = 0):
    """``num`` periods of 400 samples, each of a function of its own."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(num):
        x = torch.rand(400, 3, generator=g) * 2 - 1
        y = torch.tanh(x @ torch.randn(3, 1, generator=g)) + 0.01 * torch.randn(400, 1, generator=g)
        yield x, y, torch.arange(400) // 100


@pytest.mark.parametrize(("resolution", "distance"), [(0.0, "joint"), (0.15, "joint"),
                                                     (0.15, "shared"), (0.15, "fits")])  # fmt: skip
def test_the_candidate_screen_chooses_as_every_cluster_does(resolution, distance):
    """Past ``candidates`` clusters only the nearest get the exact evidence (and, with the joint
    distance, a distance): the same clusters as with every cluster judged, the others'
    log-likelihood -inf; up to ``candidates`` clusters nothing changes, bit for bit."""
    runs = {}
    for candidates in (0, 3, 64):
        m = EnvModelMixture(3, 1, generator=torch.Generator().manual_seed(1), distance=distance,
                            resolution=resolution, candidates=candidates)  # fmt: skip
        runs[candidates] = [m.infer(x, y, e) for x, y, e in _distinct_periods(12)]
    clusters = {c: [r.cluster for r in rs] for c, rs in runs.items()}
    assert clusters[3] == clusters[0] and max(clusters[0]) >= 6  # screened from period 5 on
    last = runs[3][-1].log_likelihood
    assert sum(math.isinf(v) for v in last[:-1]) == len(last) - 1 - 3  # only 3 judged exactly
    assert [r.log_likelihood for r in runs[64]] == [r.log_likelihood for r in runs[0]]


def test_candidates_is_checked():
    with pytest.raises(ValueError, match="candidates"):
        EnvModelMixture(2, 1, candidates=-1)
