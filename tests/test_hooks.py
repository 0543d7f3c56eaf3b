"""PeriodClock and IterationRecorder on a stock torchrl Trainer built by hand, and the
settings a hand-built ClusterInferenceHook refuses at construction."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.trainers import Trainer

from llirl.collectors import EpisodeCollector
from llirl.envs import NavigationEnv
from llirl.methods import ClusterInferenceHook, PolicyLibrary
from llirl.methods.start_rule import StartRule
from llirl.mixture import EnvModelMixture
from llirl.objectives import ReinforceLoss
from llirl.periods import IterationRecorder, LifelongState, PeriodClock
from llirl.policies import GaussianMLPActor, UniformPolicy
from llirl.transforms import TaskSchedule


class Journal:
    def __init__(self, name: str, log: list, env: NavigationEnv) -> None:
        self.name, self.log, self.env = name, log, env

    def on_period_start(self, period: int) -> None:
        self.log.append((self.name, "start", period, self.env.task[0].tolist()))

    def on_period_end(self, period: int) -> None:
        self.log.append((self.name, "end", period))


def test_hooks_on_a_plain_torchrl_trainer():
    torch.manual_seed(0)
    tasks = torch.tensor([[0.3, 0.3], [-0.3, 0.1], [0.2, -0.4]])
    base = NavigationEnv("goal", batch_size=4, horizon=10)
    schedule = TaskSchedule(tasks)
    env = TransformedEnv(base, schedule)
    actor = GaussianMLPActor(2, 2, hidden=(16,))
    collector = EpisodeCollector(env, actor, total_batches=3 * 2)
    loss = ReinforceLoss(actor)
    trainer = Trainer(
        collector=collector,
        total_frames=10**9,
        frame_skip=1,
        optim_steps_per_batch=1,
        loss_module=loss,
        optimizer=torch.optim.SGD(actor.parameters(), lr=0.01),
        progress_bar=False,
    )
    state = LifelongState(num_periods=3, iterations=2)
    clock = PeriodClock(state, schedule)
    clock.register(trainer)
    log: list = []
    clock.add_listener(Journal("a", log, base))
    clock.add_listener(Journal("b", log, base))
    IterationRecorder(state).register(trainer)
    assert PeriodClock.of(trainer) is clock

    trainer.train()

    starts = [e for e in log if e[1] == "start" and e[0] == "a"]
    assert [s[2] for s in starts] == [0, 1, 2]
    assert [s[3] for s in starts] == [t.tolist() for t in tasks]  # task set before the start
    # listeners run in order, ends before the next start
    assert [e[:3] for e in log[2:6]] == [
        ("a", "end", 0),
        ("b", "end", 0),
        ("a", "start", 1),
        ("b", "start", 1),
    ]
    assert state.complete and np.isfinite(state.returns).all()
    assert state.env_steps == collector.frames


TASKS = torch.tensor([[0.3, 0.3], [-0.3, 0.1]])


def inference_hook(library: PolicyLibrary, **kwargs) -> ClusterInferenceHook:
    """A hook on a tiny navigation env, built by hand as a user of stock parts would."""
    env = TransformedEnv(NavigationEnv("goal", batch_size=2, horizon=5), TaskSchedule(TASKS))
    actor = GaussianMLPActor(2, 2, hidden=(8,))
    explorer = EpisodeCollector(env, UniformPolicy(-0.1, 0.1, 2))
    settings = {"model": "g1", "window": 1, **kwargs}
    return ClusterInferenceHook(EnvModelMixture(4, 1), library, actor, explorer, **settings)


def test_a_hand_built_hook_starts_as_method_llirl_does():
    """Built with only what it needs, the hook compares the start candidates on the explorer's
    env and grafts the actor's trunk and ``log_std``, as ``method=llirl`` (``start: compare``,
    ``graft: [trunk, log_std]``); the paper's rule is ``comparison=None, graft=()``, and an
    explorer without a batched env (a callable) has nothing to compare on."""
    from llirl.methods.llirl import actor_entries
    from llirl.methods.start_rule import PolicyComparison

    hook = inference_hook(PolicyLibrary())
    assert isinstance(hook.comparison, PolicyComparison)
    assert hook.comparison.collector.env is hook.explorer.env
    assert hook.comparison.collector.max_steps == 5
    assert list(hook.graft) == actor_entries("graft", ["trunk", "log_std"], hook.actor)
    assert hook.start_rule == StartRule()
    paper = inference_hook(PolicyLibrary(), comparison=None, graft=())
    assert paper.comparison is None and paper.graft == ()
    bare = ClusterInferenceHook(EnvModelMixture(4, 1), PolicyLibrary(), hook.actor,
                                lambda: hook.explorer.rollout(), model="g1")  # fmt: skip
    assert bare.comparison is None
    with pytest.raises(ValueError, match="comparison must be a PolicyComparison, None or 'auto'"):
        inference_hook(PolicyLibrary(), comparison="compare")


def test_a_model_name_typo_is_refused_at_construction():
    """Not a bare KeyError at the first period, after the exploration has run."""
    expected = r"model='g_2' is not an environment model; use one of 'g1' .*'g2' .*'g3'"
    with pytest.raises(ValueError, match=expected):
        inference_hook(PolicyLibrary(), model="g_2")


def test_a_shared_entry_the_actor_lacks_is_refused_when_the_hook_is_built():
    expected = (
        r"shared: \['trunk'\] match no entry of the policy's state_dict; it has "
        r"\['log_std', 'mean_net.0.weight'.*name entries of that list"
    )
    with pytest.raises(ValueError, match=expected):
        inference_hook(PolicyLibrary(shared=["trunk"]))
    inference_hook(PolicyLibrary(shared=["log_std", "mean_net.0"]))  # entries and prefixes


def test_the_library_refuses_an_unknown_shared_entry_when_it_first_meets_the_actor():
    actor = GaussianMLPActor(2, 2, hidden=(8,))
    with pytest.raises(ValueError, match=r"shared: \['head'\] match no entry.*log_std"):
        PolicyLibrary(shared=["head"]).add(actor.state_dict())
    library = PolicyLibrary(shared=["head"])
    library.load_state_dict({"policies": [actor.state_dict()], "optimizer_states": [None],
                             "active": None})  # fmt: skip
    with pytest.raises(ValueError, match=r"shared: \['head'\] match no entry.*log_std"):
        library.load(0, actor, None)
