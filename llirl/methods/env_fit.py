"""LLIRL's settings that follow the environment: the one place they are decided.

``method.model``, ``method.explore``, ``method.explore_episodes`` and the conjugate family's
``method.mixture.noise_dof``, ``method.mixture.prior_precision`` and
``method.mixture.target_spread`` are ``auto`` by default:
LLIRL then takes :func:`fit_to_env`'s choice, made from what the environment says of itself
(:mod:`llirl.envs.traits`). A value given in place of ``auto`` is used as it is.

The rules, each measured on the envs named (docs/methods/llirl.md has the figures):

* the model form predicts what the tasks change: the reward (``g1``; ``gr`` when the env
  publishes what its reward is computed from, as the locomotion envs publish the forward
  velocity), the next state (``g2``), or both (``g3``);
* an env that publishes its reward's input is explored with three batches a period, one
  otherwise (a target velocity shows in the reward only through a velocity that uniform
  actions vary little);
* tasks that differ in a few places (navigation's puddles) are modelled with Gaussian noise, so
  that the few steps that differ are evidence rather than outliers; where they differ there
  only (the dynamics alone), LLIRL explores with the env's own explorer, which goes there, and
  fixes the models' prior precision at 0.1, since the first period's smooth data would choose a
  prior so weak that later tasks' differences read as noise;
* the resolution is a fraction of how far apart the env's tasks lie in reward, where the env
  says (``task_reward_spread``, the locomotion envs) and the model predicts the reward alone
  (``g1``, ``gr``): the explored rewards' spread says more of the exploration than of the
  tasks (Ant's line lay at 15% of its targets' range, Hopper's at 5%);
* anything else: uniform exploration, Student-t noise with 4 degrees of freedom, and the prior
  precision chosen on the first period's data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from llirl.choices import AUTO
from llirl.envs.traits import task_reward_spread, task_traits

#: ``model`` for the tasks' :attr:`~llirl.envs.traits.TaskTraits.changes`.
MODEL_FOR_CHANGES: dict[str, str] = {"reward": "g1", "dynamics": "g2", "both": "g3"}
#: The Student-t noise's degrees of freedom where no few steps carry the differences.
ROBUST_NOISE_DOF = 4.0
#: The prior precision where the tasks differ in a few places of the dynamics alone.
LOCAL_PRIOR_PRECISION = 0.1
#: Exploration batches a period on an env that publishes its reward's input.
REWARD_INPUT_BATCHES = 3
#: The model forms whose every output is a reward (``target_spread`` applies to them).
REWARD_MODELS: tuple[str, ...] = ("g1", "gr")


@dataclass(frozen=True)
class EnvFit:
    """LLIRL's env-dependent settings, as :func:`fit_to_env` chooses them for one env.

    Attributes:
        model: the environment-model form (``g1``/``g2``/``g3``/``gr``).
        explore: the exploration's behaviour policy (``uniform`` or ``env``).
        explore_episodes: exploration batches (of ``m`` episodes) per period.
        noise_dof: the environment models' Student-t degrees of freedom (``inf``: Gaussian).
        prior_precision: their weights' prior precision; ``None``: the first period's data
            choose it.
        target_spread: what the resolution is a fraction of for a model of the reward alone:
            the env's ``task_reward_spread``; ``None`` (the first period's spread of the
            targets) where the env says nothing of it.
    """

    model: str
    explore: str
    explore_episodes: int
    noise_dof: float
    prior_precision: float | None
    target_spread: float | None = None


def for_model(fit: EnvFit, kind: str) -> EnvFit:
    """``fit`` for a model of ``kind``: the env's ``target_spread`` is a spread of rewards, so
    it stays only where every output the model predicts is a reward (:data:`REWARD_MODELS`)."""
    return fit if kind in REWARD_MODELS else replace(fit, target_spread=None)


def fit_to_env(env: Any) -> EnvFit:
    """LLIRL's choices for ``env`` (a torchrl env, transformed or not), from its
    :class:`~llirl.envs.traits.TaskTraits`, its ``reward_input_dim``, its
    ``task_reward_spread`` and its explorer."""
    base = getattr(env, "base_env", env)
    traits = task_traits(base)
    publishes = int(getattr(base, "reward_input_dim", 0) or 0) > 0
    model = MODEL_FOR_CHANGES[traits.changes]
    if model == "g1" and publishes:
        model = "gr"
    only_local = traits.local and traits.changes == "dynamics"
    has_explorer = callable(getattr(base, "exploration_policy", None))
    return EnvFit(
        model=model,
        explore="env" if only_local and has_explorer else "uniform",
        explore_episodes=REWARD_INPUT_BATCHES if publishes else 1,
        noise_dof=math.inf if traits.local else ROBUST_NOISE_DOF,
        prior_precision=LOCAL_PRIOR_PRECISION if only_local else None,
        target_spread=task_reward_spread(base),
    )


def resolve(value: Any, chosen: Any) -> Any:
    """``chosen`` where the setting is ``auto``, else the value given."""
    return chosen if value == AUTO else value
