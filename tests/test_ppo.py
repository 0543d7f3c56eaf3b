"""The linear feature baseline, GAE over it, and the masked PPO loss, against hand computations."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from llirl.objectives import (
    LinearBaselineAdvantage,
    LinearFeatureBaseline,
    MaskedPPOLoss,
    baseline_features,
    discounted_reward_to_go,
    generalized_advantage,
)
from llirl.policies import GaussianMLPActor


def padded_batch(m=4, t=6, obs_dim=3, act_dim=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    lengths = torch.tensor([t, t - 2, 3, 1][:m])
    mask = torch.arange(t).unsqueeze(0) < lengths.unsqueeze(1)
    obs = torch.randn(m, t, obs_dim, generator=g)
    reward = torch.randn(m, t, generator=g) * mask
    action = torch.randn(m, t, act_dim, generator=g)
    return obs, reward, action, mask


def test_features_are_the_papers_and_zero_on_padding():
    obs, _, _, mask = padded_batch()
    feats = baseline_features(obs, mask)
    assert feats.shape == (4, 6, 2 * 3 + 4)
    i, j = 1, 2
    t = j / 100.0
    expected = torch.cat([obs[i, j], obs[i, j] ** 2, torch.tensor([t, t**2, t**3, 1.0])])
    torch.testing.assert_close(feats[i, j], expected)
    assert (feats[~mask] == 0).all()


def test_baseline_fit_equals_lstsq_on_the_same_features():
    obs, reward, _, mask = padded_batch(seed=1)
    returns = discounted_reward_to_go(reward, 0.9)
    reg = 1e-3
    baseline = LinearFeatureBaseline(3, reg_coeff=reg)
    baseline.fit(obs, mask, returns)
    x = baseline_features(obs, mask).reshape(-1, 10).double()
    y = (returns * mask).reshape(-1, 1).double()
    # Ridge regression as an ordinary least-squares problem on the augmented system.
    x_aug = torch.cat([x, reg**0.5 * torch.eye(10, dtype=x.dtype)])
    y_aug = torch.cat([y, torch.zeros(10, 1, dtype=y.dtype)])
    expected = torch.linalg.lstsq(x_aug, y_aug).solution.squeeze(-1)
    torch.testing.assert_close(baseline.weight.double(), expected, rtol=1e-4, atol=1e-5)
    values = baseline(obs, mask)
    assert values.shape == (4, 6) and (values[~mask] == 0).all()


def test_gae_lambda_one_is_return_minus_value_and_matches_a_reversed_loop():
    _, reward, _, mask = padded_batch(seed=2)
    value = torch.randn(4, 6, generator=torch.Generator().manual_seed(5)) * mask
    gamma = 0.9
    adv = generalized_advantage(reward, value, mask, gamma, 1.0)
    torch.testing.assert_close(adv, (discounted_reward_to_go(reward, gamma) - value) * mask)
    lmbda = 0.7
    adv = generalized_advantage(reward, value, mask, gamma, lmbda)
    expected = torch.zeros_like(adv)
    for i in range(4):
        running = 0.0
        n = int(mask[i].sum())
        for t in reversed(range(n)):
            next_v = value[i, t + 1] if t + 1 < n else 0.0
            delta = reward[i, t] + gamma * next_v - value[i, t]
            running = delta + gamma * lmbda * running
            expected[i, t] = running
    torch.testing.assert_close(adv, expected)


def test_advantage_hook_writes_normalised_advantages_and_values():
    obs, reward, _, mask = padded_batch(seed=3)
    batch = TensorDict(
        {"observation": obs, "next": {"reward": reward.unsqueeze(-1)}, "collector": {"mask": mask}},
        batch_size=[4, 6],
    )
    hook = LinearBaselineAdvantage(gamma=0.95)
    hook(batch)
    adv = batch["advantage"].squeeze(-1)
    assert batch["state_value"].shape == (4, 6, 1)
    assert adv[mask].mean().abs() < 1e-5
    assert adv[mask].std(unbiased=False) == pytest.approx(1.0, abs=1e-4)
    assert (adv[~mask] == 0).all()


def test_masked_ppo_loss_is_the_clipped_surrogate_over_valid_steps():
    obs, _, action, mask = padded_batch(seed=4)
    actor = GaussianMLPActor(3, 2, hidden=(8,), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        old_log_prob = actor.log_prob(obs, action) + 0.3 * torch.randn(4, 6)
    advantage = torch.randn(4, 6, generator=torch.Generator().manual_seed(6))
    batch = TensorDict(
        {
            "observation": obs,
            "action": action,
            "action_log_prob": old_log_prob,
            "advantage": advantage.unsqueeze(-1),
            "collector": {"mask": mask},
        },
        batch_size=[4, 6],
    )
    loss = MaskedPPOLoss(actor, clip_epsilon=0.2)(batch)["loss_objective"]
    ratio = torch.exp(actor.log_prob(obs, action) - old_log_prob)
    gain = torch.min(ratio * advantage, ratio.clamp(0.8, 1.2) * advantage)
    expected = -(gain * mask).sum() / mask.sum()
    torch.testing.assert_close(loss, expected)
    loss.backward()
    assert actor.log_std.grad is not None


def test_bad_ppo_settings_are_refused():
    actor = GaussianMLPActor(3, 2, hidden=(8,))
    with pytest.raises(ValueError, match="clip_epsilon"):
        MaskedPPOLoss(actor, clip_epsilon=1.5)
    with pytest.raises(ValueError, match="lmbda"):
        LinearBaselineAdvantage(lmbda=2.0)
