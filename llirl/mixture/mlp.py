"""``MLPEnvMixture``: the paper's infinite mixture of MLP environment models, updated online by EM.

One call of :meth:`MLPEnvMixture.infer` per period carries out lines 3-17 of the paper's
Algorithm 1 on that period's data ``(X_t, Y_t)``: a candidate model for a new cluster, the
predictive log-likelihood of every model (eq. 11), the posterior under the CRP prior (eq. 16,
by log-sum-exp), expansion when the candidate's posterior is the largest, EM (E-step: the
posterior with the updated models; M-step: a posterior-scaled gradient step on every model,
eq. 18) until the posterior settles, and the identity ``l* = argmax`` of the updated likelihood.
Only the current period's data is used, and it is not kept: the mixture is fully streaming.

These are the paper's environment models (MLPs, a constant ``sigma``, gradient M-steps); the
default of LLIRL is :class:`~llirl.mixture.conjugate.EnvModelMixture`, whose likelihood is in
the data's own units and whose expansion test does not depend on a fitting budget.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict
from torch import nn

from llirl.choices import CandidateInit, LikelihoodMode, ModelOptimizer, check_settings
from llirl.errors import NumericalError
from llirl.mixture.information import integrated_time
from llirl.mixture.loss import MixtureMStepLoss
from llirl.mixture.mixture import (
    MIN_POSTERIOR,
    InferenceResult,
    MixtureBase,
    check_batch,
    episode_sum,
)
from llirl.policies.gaussian import mlp


class MLPEnvModel(nn.Module):
    """One cluster's MLP environment model ``g(x)``, the ``mlp`` family's network; 2 x 200 ReLU by
    default, as in the paper.

    Args:
        in_dim: input width, ``h * (obs_dim + act_dim)``.
        out_dim: output width, ``h * output_dim(kind)``.

    Keyword Args:
        hidden: hidden layer sizes. Defaults to ``(200, 200)``.
        generator: the generator of the initial weights (Xavier-uniform, zero biases).
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        *,
        hidden: Sequence[int] = (200, 200),
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.in_dim, self.out_dim, self.hidden = int(in_dim), int(out_dim), tuple(hidden)
        self.net = mlp(self.in_dim, self.out_dim, self.hidden, generator=generator)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class MLPEnvMixture(MixtureBase):
    """A growing library of MLP environment models with a CRP prior (the paper's).

    Its defaults are what ``method=llirl method/mixture=mlp`` runs; the paper's literal forms
    are ``zeta=1.0, likelihood="sum", normalise=False`` (the ``llirl_literal`` variant).

    Args:
        in_dim: model input width, ``h * (obs_dim + act_dim)``.
        out_dim: model output width.

    Keyword Args:
        zeta: CRP concentration, ``>= 0``. Defaults to ``1e-9``.
        sigma: the constant standard deviation of the Gaussian likelihood. Defaults to ``0.25``.
        likelihood: ``"sum"``: the log of eq. 11's product over samples; ``"mean"``: the mean
            per-sample log-likelihood times ``temperature``; ``"episode"``: the mean over each
            episode's samples, summed over episodes; ``"ess"``: the sum over the integrated
            autocorrelation time of the per-step log-likelihoods (effective samples). Defaults to
            ``"ess"``.
        normalise: models on inputs and targets scaled by the first period's statistics
            (``sigma`` is then in those units). Defaults to ``True`` (``False``: the paper's raw
            units).
        temperature: the scale of the ``"mean"`` log-likelihood. Defaults to ``1.0``.
        hard_counts: CRP counts of assignments instead of posterior sums. Defaults to ``False``.
        model_lr: ``beta``, the M-step learning rate. Defaults to ``1e-3``.
        model_optimizer: ``"adam"`` or ``"sgd"``. Defaults to ``"adam"``.
        model_batch_size: minibatch size of the M-step. Defaults to ``32``.
        model_epochs: passes over the period's data per M-step. Defaults to ``1``.
        em_steps: the most EM iterations per period. Defaults to ``5``.
        em_tol: EM stops when no posterior entry moves more than this. Defaults to ``1e-3``.
        candidate_init: ``"random"`` (fresh weights) or ``"copy_best"`` (a copy of the existing
            model that fits the period's data best). Defaults to ``"random"``.
        hidden: hidden sizes of every model. Defaults to ``(200, 200)``.
        generator: the (CPU) generator of model weights and minibatch order.
        device: where the models live. Defaults to ``"cpu"``.
    """

    loss_module: MixtureMStepLoss

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        *,
        zeta: float = 1e-9,
        sigma: float = 0.25,
        likelihood: LikelihoodMode = "ess",
        normalise: bool = True,
        temperature: float = 1.0,
        hard_counts: bool = False,
        model_lr: float = 1e-3,
        model_optimizer: ModelOptimizer = "adam",
        model_batch_size: int = 32,
        model_epochs: int = 1,
        em_steps: int = 5,
        em_tol: float = 1e-3,
        candidate_init: CandidateInit = "random",
        candidate_fit_epochs: int = 1,
        holdout: float = 0.5,
        hidden: Sequence[int] = (200, 200),
        generator: torch.Generator | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(in_dim, out_dim, zeta=zeta, likelihood=likelihood,
                         temperature=temperature, hard_counts=hard_counts, normalise=normalise,
                         device=device)  # fmt: skip
        check_settings(candidate_init=candidate_init, holdout=holdout,
                       model_optimizer=model_optimizer, sigma=sigma, model_lr=model_lr)  # fmt: skip
        self.sigma = float(sigma)
        self.model_lr = float(model_lr)
        self.model_optimizer = model_optimizer
        self.model_batch_size = int(model_batch_size)
        self.model_epochs = int(model_epochs)
        self.em_steps = int(em_steps)
        self.em_tol = float(em_tol)
        self.candidate_init = candidate_init
        self.candidate_fit_epochs = int(candidate_fit_epochs)
        self.holdout = float(holdout)
        self.hidden = tuple(hidden)
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.models = nn.ModuleList()
        # Not registered as a child: it shares ``models``, whose weights belong to the mixture's
        # own state dict.
        object.__setattr__(self, "loss_module", MixtureMStepLoss(self.models, sigma=self.sigma))
        self._optimizers: list[torch.optim.Optimizer] = []

    # ------------------------------------------------------------------------------ models
    @property
    def num_clusters(self) -> int:
        return len(self.models)

    def make_model(self) -> MLPEnvModel:
        model = MLPEnvModel(self.in_dim, self.out_dim, hidden=self.hidden, generator=self.generator)
        return model.to(self.device)

    def candidate(self, log_likelihood: torch.Tensor) -> MLPEnvModel:
        """The model of the potential new cluster ``L + 1``, given the existing models'
        log-likelihoods of this period's data (used by ``copy_best``)."""
        if self.candidate_init == "copy_best" and self.num_clusters:
            best = self.models[int(log_likelihood.argmax())]
            assert isinstance(best, MLPEnvModel)
            return copy.deepcopy(best)
        return self.make_model()

    def _optimizer_for(self, model: nn.Module) -> torch.optim.Optimizer:
        if self.model_optimizer == "adam":
            return torch.optim.Adam(model.parameters(), lr=self.model_lr, fused=True)
        return torch.optim.SGD(model.parameters(), lr=self.model_lr)

    def _add(self, model: MLPEnvModel) -> None:
        self.models.append(model)
        self._optimizers.append(self._optimizer_for(model))

    # -------------------------------------------------------------------------- inference
    @torch.no_grad()
    def log_likelihood(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Predictive log-likelihood of ``(X, Y)`` under each model, ``[L]`` (float64); changes
        nothing.

        ``"sum"`` is eq. 11 in log space, ``sum_i log N(y_i; g(x_i), sigma^2 I)``; ``"mean"`` is
        the mean over samples times ``temperature``; ``"episode"`` sums each episode's mean.
        """
        x, y, episodes = check_batch(x, y, episodes, self.in_dim, self.out_dim, self.device)
        xn, yn = self.x_norm(x), self.y_norm(y)
        return self._reduce(self._sample_log_likelihood(xn, yn, list(self.models)), episodes)

    @torch.no_grad()
    def _sample_log_likelihood(
        self, x: torch.Tensor, y: torch.Tensor, models: Sequence[nn.Module]
    ) -> torch.Tensor:
        """``log N(y_i; g_l(x_i), sigma^2 I)`` for every model and sample, ``[L, N]`` (float64)."""
        if not models:
            return torch.zeros(0, x.shape[0], dtype=torch.float64)
        rows = [self.loss_module.sample_log_likelihood(m, x, y) for m in models]
        return torch.stack(rows).to(torch.float64)

    def _reduce(
        self,
        per_sample: torch.Tensor,
        episodes: torch.Tensor | None = None,
        keep: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Per-model log-likelihood from per-sample values (of the samples ``keep`` selects)."""
        if keep is not None:
            per_sample = per_sample[:, keep]
            episodes = None if episodes is None else episodes[keep]
        if self.likelihood_mode == "sum":
            return per_sample.sum(-1)
        if self.likelihood_mode == "mean":
            return per_sample.mean(-1) * self.temperature
        if self.likelihood_mode == "ess":
            # each model's per-step log-likelihoods counted as N / tau independent steps
            return per_sample.sum(-1) / integrated_time(per_sample, episodes)
        return episode_sum(per_sample, episodes)

    def m_step(self, x: torch.Tensor, y: torch.Tensor, posterior: torch.Tensor) -> list[int]:
        """One M-step (eq. 18): every model descends its NLL with a step scaled by its posterior.

        With SGD the loss of model ``l`` is weighted by ``P_l`` at learning rate ``beta``, which
        is eq. 18. Adam is invariant to the scale of the loss, so there ``P_l`` scales the step
        size instead (``lr = beta * P_l``), as in the authors' code. Models with a posterior
        below ``1e-6`` are skipped.

        Returns:
            The indices of the models that took a step.
        """
        return self._descend(self.loss_module, self._optimizers, posterior, x, y, self.model_epochs)

    def _descend(
        self,
        loss_module: MixtureMStepLoss,
        optimizers: Sequence[torch.optim.Optimizer],
        posterior: torch.Tensor,
        x: torch.Tensor,
        y: torch.Tensor,
        epochs: int,
    ) -> list[int]:
        scale_lr = self.model_optimizer == "adam"
        active = [i for i, p in enumerate(posterior.tolist()) if p >= MIN_POSTERIOR]
        weights = torch.zeros(len(optimizers))
        for i in active:
            p = float(posterior[i])
            weights[i] = 1.0 if scale_lr else p
            for group in optimizers[i].param_groups:
                group["lr"] = self.model_lr * (p if scale_lr else 1.0)
        n = x.shape[0]
        bs = min(self.model_batch_size, n)
        for _ in range(epochs):
            order = torch.randperm(n, generator=self.generator)
            for start in range(0, n, bs):
                idx = order[start : start + bs]
                batch = TensorDict({"x": x[idx], "y": y[idx], "weight": weights}, batch_size=[])
                loss = loss_module(batch)["loss_nll"]
                for i in active:
                    optimizers[i].zero_grad()
                loss.backward()
                for i in active:
                    optimizers[i].step()
        return active

    def split(self, episodes: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Boolean masks ``(fit, held_out)`` over samples: the last ``holdout`` of the episodes
        are held out. ``None`` when there is no split (no fitting of the candidate, or fewer
        than two episodes)."""
        if episodes is None or self.candidate_fit_epochs == 0 or self.holdout == 0:
            return None
        ids = torch.unique(episodes)
        n_out = round(self.holdout * len(ids))
        if len(ids) < 2 or n_out < 1 or n_out >= len(ids):
            return None
        held_out = torch.isin(episodes, ids[len(ids) - n_out :])
        return ~held_out, held_out

    def absorb(self, x: torch.Tensor, y: torch.Tensor, cluster: int) -> None:
        """Fits cluster ``cluster``'s model to data known to come from it (more exploration of
        the environment it was inferred for), one M-step with all the weight on it; the CRP
        counts are left as they are."""
        x, y, _ = check_batch(x, y, None, self.in_dim, self.out_dim, self.device)
        posterior = torch.zeros(self.num_clusters, dtype=torch.float64)
        posterior[cluster] = 1.0
        self.m_step(self.x_norm(x), self.y_norm(y), posterior)

    def infer(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> InferenceResult:
        """Algorithm 1, lines 3-17, for one period; updates the models and the CRP counts.

        Args:
            x: the period's inputs ``[N, in_dim]``.
            y: the period's targets ``[N, out_dim]``.
            episodes: the episode of each sample ``[N]``. With it (and ``candidate_fit_epochs``
                > 0), the candidate is first fitted to the windows of the first episodes and the
                expansion is decided on the held-out rest, so that the candidate stands for "a
                new cluster that has seen data like this" rather than an untrained network, and
                is judged on data it was not fitted to. It also defines the units of the
                ``"episode"`` likelihood.

        Returns:
            The prior, likelihoods, posteriors, expansion and chosen cluster (0-based).
        """
        x, y, episodes = check_batch(x, y, episodes, self.in_dim, self.out_dim, self.device)
        self.x_norm.fit(x)
        self.y_norm.fit(y)
        x, y = self.x_norm(x), self.y_norm(y)
        log_prior = self.prior.log_prior()
        per_sample, candidate, log_lik = self._with_candidate(x, y, episodes)
        initial_log = torch.log_softmax(log_lik + log_prior, dim=0)
        initial = initial_log.exp()
        expanded = int(initial.argmax()) == self.num_clusters  # the candidate is the most probable
        if expanded:
            self._add(candidate)
        keep = self.num_clusters
        per_sample = per_sample[:keep]
        posterior = self.posterior(log_lik[:keep], log_prior[:keep])
        posterior, updated, steps = self._em(
            x, y, episodes, per_sample, posterior, log_prior[:keep]
        )
        for name, values in (("log-likelihood", updated), ("posterior", posterior)):
            if not bool(torch.isfinite(values).all()):
                raise NumericalError(f"environment-model {name}")
        cluster = int(updated.argmax())
        self.prior.observe(posterior)
        return InferenceResult(
            log_prior=log_prior.tolist(),
            log_likelihood=log_lik.tolist(),
            initial_log_posterior=initial_log.tolist(),
            initial_posterior=initial.tolist(),
            expanded=expanded,
            posterior=posterior.tolist(),
            updated_log_likelihood=updated.tolist(),
            cluster=cluster,
            num_clusters=self.num_clusters,
            em_steps=steps,
            num_samples=int(x.shape[0]),
        )

    def _with_candidate(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None
    ) -> tuple[torch.Tensor, MLPEnvModel, torch.Tensor]:
        """``(per-sample log-likelihoods [L + 1, N], the candidate, the expansion test's
        log-likelihoods [L + 1])``: the candidate made (and fitted to the first episodes when
        ``candidate_fit_epochs`` > 0), the test on the held-out rest."""
        # Per-sample log-likelihoods of every model, kept through EM: a model that takes no
        # M-step keeps its values, so each E-step evaluates only the models that changed.
        per_sample = self._sample_log_likelihood(x, y, list(self.models))
        candidate = self.candidate(self._reduce(per_sample, episodes))
        masks = self.split(episodes)
        held_out = None if masks is None else masks[1]
        if masks is not None:
            loss = MixtureMStepLoss(nn.ModuleList([candidate]), sigma=self.sigma)
            opt = self._optimizer_for(candidate)
            fit = masks[0]
            self._descend(loss, [opt], torch.ones(1), x[fit], y[fit], self.candidate_fit_epochs)
        per_sample = torch.cat([per_sample, self._sample_log_likelihood(x, y, [candidate])])
        return per_sample, candidate, self._reduce(per_sample, episodes, held_out)

    def _em(
        self,
        x: torch.Tensor,
        y: torch.Tensor,
        episodes: torch.Tensor | None,
        per_sample: torch.Tensor,
        posterior: torch.Tensor,
        log_prior: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, int]:
        """EM from ``posterior`` until no entry moves more than ``em_tol`` (or ``em_steps``);
        returns ``(posterior, updated log-likelihoods, steps)``. ``per_sample`` is updated in
        place for the models that took an M-step."""
        steps = 0
        updated = self._reduce(per_sample, episodes)
        for steps in range(1, self.em_steps + 1):  # noqa: B007  (steps is reported)
            active = self.m_step(x, y, posterior)
            models = [self.models[i] for i in active]
            per_sample[active] = self._sample_log_likelihood(x, y, models)
            updated = self._reduce(per_sample, episodes)
            new_posterior = self.posterior(updated, log_prior)
            moved = float((new_posterior - posterior).abs().max())
            posterior = new_posterior
            if moved < self.em_tol:
                break
        return posterior, updated, steps

    # ------------------------------------------------------------------------------ state
    def get_extra_state(self) -> dict[str, Any]:
        return {
            "num_models": self.num_clusters,
            "optimizers": [opt.state_dict() for opt in self._optimizers],
            "generator": self.generator.get_state(),
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:
        for opt, opt_state in zip(self._optimizers, state["optimizers"], strict=True):
            opt.load_state_dict(opt_state)
        self.generator.set_state(state["generator"])

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        """Loads a state, first growing the library to the saved number of models."""
        num = state_dict.get("_extra_state", {}).get("num_models", 0)
        while self.num_clusters < num:
            self._add(self.make_model())
        return super().load_state_dict(state_dict, strict=strict, assign=assign)


__all__ = ["MLPEnvMixture"]
