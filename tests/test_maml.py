"""MAML: the functional inner step by hand, second-order meta-gradients, meta-training helps."""

from __future__ import annotations

import copy
import logging

import numpy as np
import pytest
import torch

from llirl.collectors import EpisodeCollector
from llirl.envs import NavigationEnv
from llirl.errors import RunInterrupted
from llirl.objectives import ReinforceLoss
from llirl.rundir import PRETRAIN_FILE
from llirl.storage import encode, read_verified
from llirl.trainer import build_run
from tests.conftest import TINY, compose_config, returns_before_and_after_pretraining


def tiny_maml(tmp_path, *extra):
    cfg = compose_config(*TINY, "method=maml", "method.meta_batch=2", "policy.hidden=[8]",
                         "method.pretrain_iterations=1",
                         f"method.pretrain_cache_dir={tmp_path / 'cache'}", *extra)  # fmt: skip
    return build_run(cfg, tmp_path / "run")


def task_batch(run, k: int = 2, m: int = 4):
    """A [k, m, T] batch: task i's rows collected with the meta-policy."""
    env = NavigationEnv("goal", batch_size=k * m, horizon=30)
    env.set_task(torch.tensor([[0.3, 0.3], [-0.3, 0.1]]).repeat_interleave(m, 0))
    torch.manual_seed(0)
    batch = EpisodeCollector(env, run.actor).rollout()
    return batch.reshape(k, m, -1)


def test_inner_step_equals_a_hand_made_gradient_step(tmp_path):
    run = tiny_maml(tmp_path)
    maml = run.method
    batch = task_batch(run)
    meta = dict(run.actor.named_parameters())
    fast = {n: p.detach().unsqueeze(0).expand(2, *p.shape) for n, p in meta.items()}
    got = maml.inner_step(fast, maml.task_data(batch))
    for k in range(2):
        actor = copy.deepcopy(run.actor)
        loss = ReinforceLoss(actor, gamma=run.loss.gamma)(batch[k])["loss_objective"]
        grads = torch.autograd.grad(loss, list(actor.parameters()))
        norm = torch.sqrt(sum(g.pow(2).sum() for g in grads))
        scale = min(1.0, maml.inner_max_grad_norm / (float(norm) + 1e-6))
        for (name, p), g in zip(actor.named_parameters(), grads, strict=True):
            expected = p - maml.inner_lr * scale * g
            assert torch.allclose(got[name][k], expected, atol=1e-6), name


def test_second_order_meta_gradient_reaches_the_meta_parameters(tmp_path):
    grads = {}
    for order in ("second", "first"):
        run = tiny_maml(tmp_path / order, f"method.first_order={order == 'first'}")
        maml = run.method
        batch = task_batch(run)
        meta = dict(run.actor.named_parameters())
        fast = {n: p.unsqueeze(0).expand(2, *p.shape) for n, p in meta.items()}
        fast = maml.inner_step(fast, maml.task_data(batch))
        loss = torch.func.vmap(maml.task_loss)(fast, maml.task_data(batch)).mean()
        grads[order] = torch.autograd.grad(loss, list(meta.values()))
    assert all(torch.isfinite(g).all() and g.abs().sum() > 0 for g in grads["second"])
    # the second-order terms change the meta-gradient
    assert any(not torch.allclose(a, b) for a, b in zip(grads["second"], grads["first"],
                                                         strict=True))  # fmt: skip


def test_maml_end_to_end(tmp_path):
    run = tiny_maml(tmp_path)
    summary = run.train()
    assert summary["status"] == "complete" and summary["method"] == "maml"
    # one meta-iteration: 2 tasks x 4 episodes, before and after the inner step
    assert 0 < summary["pretrain_env_steps"] <= 2 * 2 * 4 * 100


def test_meta_training_improves_the_return_on_random_tasks(tmp_path):
    before, after = returns_before_and_after_pretraining(
        tmp_path, "method=maml", "method.pretrain_iterations=15", "method.meta_batch=8",
        "method.outer_lr=0.01",
    )  # fmt: skip
    # measured: about -92 before and -40 after 15 meta-iterations
    assert after > before + 10, (before, after)


def _meta_trained(tmp_path, *extra):
    """A tiny run of six meta-iterations, no cache: what a continued meta-training must equal."""
    return tiny_maml(tmp_path, "method.pretrain_iterations=6", "method.pretrain_cache=false",
                     "method.pretrain_checkpoint_s=0", *extra)  # fmt: skip


def _stopped_after(run, iterations: int) -> None:
    """Trains ``run`` as if SIGINT came during meta-iteration ``iterations + 1``."""
    calls, stop_if_asked = [0], run.stop_if_asked

    def stop_if_asked_late() -> None:
        calls[0] += 1
        if calls[0] == iterations:
            run.request_stop()
        stop_if_asked()

    run.stop_if_asked = stop_if_asked_late
    with pytest.raises(RunInterrupted):
        run.train()


def _same_result(run, ref) -> bool:
    """The same universal policy, pre-training steps and returns, bit for bit."""
    a, b = run.method, ref.method
    same_policy = all(torch.equal(a.universal[k], b.universal[k]) for k in b.universal) and set(
        a.universal
    ) == set(b.universal)
    same_steps = a.pretrain_info["pretrain_env_steps"] == b.pretrain_info["pretrain_env_steps"]
    return same_policy and same_steps and np.array_equal(run.state.returns, ref.state.returns)


def test_meta_training_stopped_midway_continues_bit_identically(tmp_path, caplog):
    ref = _meta_trained(tmp_path / "ref")
    ref.train()
    _stopped_after(_meta_trained(tmp_path / "run"), 3)
    path = tmp_path / "run" / "run" / PRETRAIN_FILE
    saved = read_verified(path)
    assert saved["iteration"] == 3 and saved["env_steps"] > 0
    again = _meta_trained(tmp_path / "run")  # a new process builds the run again
    with caplog.at_level(logging.INFO, logger="llirl.methods.pretrained"):
        again.train()
    assert f"continuing the pre-training after iteration 3 ({path})" in caplog.text
    assert _same_result(again, ref)
    # the first period's checkpoint holds the result: the progress file is gone
    assert not path.exists()


@pytest.mark.parametrize("damage", ["other settings", "torn", "wrong shapes"])
def test_meta_training_progress_of_other_settings_or_damaged_is_passed_over(
    tmp_path, caplog, damage
):
    ref = _meta_trained(tmp_path / "ref")
    ref.train()
    extra = ["method.outer_lr=0.01"] if damage == "other settings" else []
    _stopped_after(_meta_trained(tmp_path / "run", *extra), 3)
    path = tmp_path / "run" / "run" / PRETRAIN_FILE
    if damage == "torn":
        path.write_bytes(path.read_bytes()[:-10])
    if damage == "wrong shapes":  # this run's key and an actor that loads only in part
        saved = read_verified(path)
        saved["actor"]["log_std"] = torch.zeros(7)
        path.write_bytes(encode(saved))
    run = _meta_trained(tmp_path / "run")
    with caplog.at_level(logging.WARNING):
        run.train()
    assert f"{path} is not used" in caplog.text and "pre-training from the start" in caplog.text
    assert _same_result(run, ref)
