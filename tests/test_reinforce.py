"""REINFORCE loss and reward-to-go against hand computations."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from llirl.objectives import ReinforceLoss, discounted_reward_to_go
from llirl.policies import GaussianMLPActor


class LinearLogProb(torch.nn.Module):
    """log pi(a | s) = theta * s[0]: the gradient of the loss is then hand-computable."""

    def __init__(self) -> None:
        super().__init__()
        self.theta = torch.nn.Parameter(torch.tensor(2.0))

    def log_prob(self, observation, action):
        return self.theta * observation[..., 0]


def batch() -> TensorDict:
    obs = torch.tensor([[[1.0], [2.0], [3.0]], [[1.0], [-1.0], [4.0]]])
    reward = torch.tensor([[1.0, 2.0, 3.0], [1.0, 1.0, 5.0]])
    mask = torch.tensor([[True, True, True], [True, True, False]])
    return TensorDict(
        {
            "observation": obs,
            "action": torch.zeros(2, 3, 1),
            "next": {"reward": reward.unsqueeze(-1)},
            "collector": {"mask": mask},
        },
        batch_size=[2, 3],
    )


def test_reward_to_go_by_hand():
    r = torch.tensor([[1.0, 2.0, 3.0], [1.0, 1.0, 0.0]])
    g = discounted_reward_to_go(r, 0.5)
    assert g.tolist() == [[2.75, 3.5, 3.0], [1.5, 1.0, 0.0]]
    assert discounted_reward_to_go(r, 1.0).tolist() == [[6.0, 5.0, 3.0], [2.0, 1.0, 0.0]]


def test_loss_and_gradient_by_hand():
    actor = LinearLogProb()
    loss_td = ReinforceLoss(actor, gamma=0.5)(batch())
    # G = [[2.75, 3.5, 3], [1.5, 1, 0]] (the masked reward 5 never counts); 5 valid steps
    weighted = 1 * 2.75 + 2 * 3.5 + 3 * 3.0 + 1 * 1.5 + (-1) * 1.0
    assert loss_td["loss_objective"].item() == pytest.approx(-2.0 * weighted / 5)
    loss_td["loss_objective"].backward()
    assert actor.theta.grad.item() == pytest.approx(-weighted / 5)


def test_gaussian_log_prob_matches_torch_distributions():
    actor = GaussianMLPActor(2, 2, hidden=(8,), init_std=0.7)
    obs, act = torch.randn(5, 2), torch.randn(5, 2)
    td = TensorDict({"observation": obs}, batch_size=[5])
    expected = actor.get_dist(td).log_prob(act)
    assert torch.allclose(actor.log_prob(obs, act), expected, atol=1e-6)
    action, log_prob = actor.sample(obs)
    assert torch.allclose(log_prob, actor.get_dist(td).log_prob(action), atol=1e-5)


def test_actor_init_and_module_interface():
    actor = GaussianMLPActor(2, 2)
    linears = [m for m in actor.mean_net if isinstance(m, torch.nn.Linear)]
    assert [lin.out_features for lin in linears] == [200, 200, 2]
    assert all(torch.count_nonzero(lin.bias) == 0 for lin in linears)
    assert torch.allclose(actor.log_std.exp(), torch.ones(2))
    td = actor(TensorDict({"observation": torch.zeros(3, 2)}, batch_size=[3]))
    assert td["action"].shape == (3, 2) and td["action_log_prob"].shape == (3,)


def test_gamma_range():
    with pytest.raises(ValueError, match="gamma"):
        ReinforceLoss(LinearLogProb(), gamma=0.0)
    with pytest.raises(ValueError, match="gamma"):
        ReinforceLoss(LinearLogProb(), gamma=1.5)
