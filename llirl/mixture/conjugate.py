"""``EnvModelMixture``: the infinite mixture with Bayesian environment models, exact and online.

Each cluster's environment model is a Bayesian linear regression on one fixed feature map shared
by all clusters (a constant, the normalised inputs, and random Fourier features of them), with a
normal-inverse-gamma prior: unknown weights, and an unknown noise variance per output that the
data estimate. Such a model is summarised exactly by a few sufficient statistics
(``n, Phi^T Phi, Phi^T Y, diag(Y^T Y)``), so that

* a cluster's predictive likelihood of a period's data is a ratio of two marginal likelihoods in
  closed form, the Bayesian answer to "how well does what this cluster has seen predict this",
  in the data's own units and with the noise the cluster's own data calls for;
* a *new* cluster's predictive is the prior's marginal likelihood: no candidate network is
  fitted, so whether the data calls for a new cluster does not depend on a fitting budget, only
  on the evidence and the CRP prior, where ``zeta`` acts as the concentration of a Dirichlet
  process mixture;
* the M-step of eq. 18 becomes exact: the period's statistics, weighted by the posterior, are
  added to every cluster's. Nothing of the period's data is kept but those sums.

The likelihood is counted in effective samples by default (``likelihood="ess"``): the steps of
one episode share the agent's path and the model's errors along it, so treating them as
independent would make every small difference look like overwhelming evidence, while counting one
unit per episode makes the answer depend on where the exploration was cut into episodes. The
effective sample size of the per-step log-likelihood ratios depends on neither. The noise is
Student-t by default (``noise_dof``), so that the few steps of a real environment that no smooth
model fits (walls, clipping) do not hide the differences between tasks.

Exact evidence grows with every step, so once a model predicts well any difference between two
visits, however small, is decisive: the known failure of Dirichlet-process mixtures whose
components are even slightly wrong (more data, more clusters). The ``resolution`` bounds it: a
period whose environment lies within ``r`` (a fraction of the targets' spread, RMS over the
explored inputs) of some cluster's joins the nearest on a coarsened likelihood that does not grow
with the data; above it the exact evidence judges as before. How far apart two environments lie
is read from the one model fitted to both (:meth:`EnvModelMixture.joint_distance`): two fits of
one function from different explorations differ most where one of them extrapolates, a common
fit does not extrapolate, and it misfits the two only where they really differ.
"""

from __future__ import annotations

import math
from typing import Any, Literal, overload

import torch

from llirl.choices import DistanceRule, LikelihoodMode, check_settings
from llirl.errors import NumericalError
from llirl.mixture.information import integrated_time
from llirl.mixture.mixture import MIN_POSTERIOR, InferenceResult, MixtureBase, check_batch
from llirl.mixture.regression import (
    LENGTHSCALES,
    PRIOR_PRECISIONS,
    RandomFeatures,
    choose_hyperparameters,
    posterior,
    student_t_weights,
    sums,
)

#: With a resolution: a period's coarsened evidence counts as this many samples at the
#: resolution, so that the CRP prior (about 21 nats at zeta 1e-9) moves the line between "the
#: same" and "new" by about 10% of the resolution.
RESOLUTION_SAMPLES = 200.0

#: The least share of inputs :meth:`EnvModelMixture.overlap` reports: explorations that share
#: nothing put the shared distance at ten times the joint one, not at infinity.
MIN_OVERLAP = 0.01


class EnvModelMixture(MixtureBase):
    """A growing library of Bayesian environment models with a CRP prior: the mixture LLIRL
    uses (``method/mixture=conjugate``), with the defaults ``method=llirl`` runs on an env
    config that sets nothing of its own.

    Args:
        in_dim: model input width, ``h * (obs_dim + act_dim)``.
        out_dim: model output width.

    Keyword Args:
        zeta: CRP concentration, ``>= 0``; ``0`` keeps one cluster. Defaults to ``1e-9``: a new
            cluster needs about 20 nats more evidence than an old one, counted in independent
            steps (``likelihood="ess"``), which the first visits of distinct tasks give many
            times over and revisits rarely do (measured on eight environments).
        likelihood: ``"ess"`` (each cluster's evidence against a new one divided by the
            integrated autocorrelation time of its per-step log-likelihood ratios: counted in
            effective samples, whatever the episode boundaries; see
            :mod:`llirl.mixture.information`), ``"episode"`` (the log predictive times episodes /
            samples: one unit of evidence per episode), ``"sum"`` (samples taken as independent,
            as eq. 11 does) or ``"mean"`` (per sample, times ``temperature``). Defaults to
            ``"ess"``.
        temperature: the scale of the ``"mean"`` log-likelihood. Defaults to ``1.0``.
        hard_counts: CRP counts of assignments instead of posterior sums. Defaults to ``False``.
        num_features: random Fourier features on top of the constant and the inputs. Defaults
            to ``256``.
        lengthscale: their lengthscale, relative to a normalised input's norm; ``None`` (the
            default) chooses it from :data:`LENGTHSCALES` by the marginal likelihood of the first
            period's data (empirical Bayes), so that it follows the environment.
        prior_precision: ``alpha``, the weights' prior precision relative to the noise's;
            ``None`` (the default) chooses it from :data:`PRIOR_PRECISIONS` in the same way.
        min_sigma: the prior guess of the noise std, in normalised units (the inverse-gamma prior
            has shape 1 and scale ``min_sigma^2``): errors this small count as noise. Defaults to
            ``0.05``.
        noise_dof: Student-t noise with these degrees of freedom (a Gaussian whose precision
            each sample scales, found by reweighting; see :meth:`_robust_weights`): a step no
            smooth model fits, a wall, a clipped state, weighs almost nothing instead of
            inflating the noise estimate until real differences vanish. ``None`` or ``inf``
            (the t-distribution's limit): Gaussian noise, the exact conjugate model. Defaults
            to ``4.0``.
        resolution: ``r``, the smallest difference between environments that can open a
            cluster, as a fraction of the targets' spread (the first period's, per output):
            a period whose environment lies within ``r`` of a cluster's (RMS over the explored
            inputs, on the output where they differ most; ``distance``) joins the nearest such
            cluster, whatever the exact evidence says, which any difference at all makes
            decisive once the model predicts well; beyond it the exact evidence judges.
            ``0``: the exact evidence alone (the paper's rule). Defaults to ``0.15``.
        target_spread: the difference between two environments' targets that the resolution
            is a fraction of, in the targets' own units; ``None``: the first period's spread
            of the targets (their standard deviation, per output). An env knows how far apart
            its tasks lie where the explored targets do not tell it: a locomotion env's
            exploration spreads the forward velocity, and with it the reward, over a range
            unrelated to its targets' (Ant's uniform actions spread the velocity 0.76 for
            targets in [0, 0.5], Hopper's 0.34 for [0, 1]), so a fraction of the explored
            spread is 15% of Ant's range and 5% of Hopper's; a fraction of the tasks' own
            spread in the reward is one share of every range. LLIRL passes the env's
            ``task_reward_spread`` where its model predicts the reward alone
            (``method.mixture.target_spread: auto``). Defaults to ``None``.
        distance: how far apart the period's environment and a cluster's lie: ``"shared"``
            (the joint distance over the inputs both explorations share: ``"joint"`` divided by
            the square root of their :meth:`overlap`), ``"joint"`` (:meth:`joint_distance`: how
            much the one model fitted to both misfits each beyond its own fit, scaled to the
            difference of the two functions) or ``"fits"`` (:meth:`fit_distance`: the
            difference of the two fits, the first rule). Two explorations of one environment
            cover different inputs, and each fit extrapolates where the other has data:
            measured on navigation goals revisited exactly (uniform exploration, 12 pairs), the
            fits lay 0.04 to 0.37 apart, the joint distance 0.03 to 0.06, and goals 0.1 apart
            0.18 to 0.44 against 0.14 to 0.23. The joint fit misfits only where both have data,
            so where the explorations share little of their inputs its misfit, averaged over
            all of them, reads a real difference as a small one: stock Pendulum, one uniform
            episode a period (a hanging and a swinging pendulum share a third of their inputs),
            joined gravity 2 to 9.8 on 6 seeds of 40 under ``"joint"`` and 3 under
            ``"shared"``, while on the whole runs of navigation and Hopper measured the
            explorations of a revisit share 0.85 to 1.0 of their inputs and ``"shared"`` joins
            what ``"joint"`` joins. Defaults to ``"shared"``.
        resolution_clusters: ``L0``: with more clusters than this, the resolution grows with
            the library, ``r * L / L0`` at ``L`` clusters (:attr:`effective_resolution`): a
            library that already covers the tasks with many clusters opens another only for a
            task far from all of them. Nothing tells an i.i.d. sequence from a recurring one in
            its first periods, so a fixed resolution fine enough for jittered revisits of a few
            sites (0.15) gives a cluster to most i.i.d. tasks (Type I, 50 goals: 38), and one
            coarse enough for few i.i.d. clusters (0.45: 11) merges sites 0.2 apart, a third of
            the random three-site sequences; a resolution that grows only once the library is
            larger than the sites a sequence revisits serves both (the mixture alone, Type I:
            ``L0 = 3`` gives 11.0 clusters for 50 goals and 0.93 adjusted Rand index on 3-4
            jittered sites, against 0.91 fixed; it costs sequences of 6-10 sites, 0.84 against
            0.91, where ``L0 = 4`` gives 12.8 clusters, 0.92 and 0.89). ``0``: a fixed
            resolution. Defaults to ``3``.
        candidates: with more clusters than this, the exact evidence (a Cholesky factor of
            an ``F x F`` matrix per cluster, most of an inference's cost) is computed for the
            ``candidates`` clusters nearest the period (:meth:`fit_distance`, a product per
            cluster: twenty times cheaper) and the others get none (log-likelihood ``-inf``):
            the cost of a period no longer grows with the library past this size. The fits'
            distances and the effective-sample correction still see every cluster; the joint
            distance, which needs that factor, and so the coarsened evidence, the candidates
            only. ``0``: every cluster, always. Defaults to ``64``, above the clusters
            of any 50-period run measured, which are therefore unchanged.
        normalise: inputs and targets scaled by the first period's statistics. Defaults to
            ``True``.
        generator: draws the random features.
        device: where the statistics live (they are float64). Defaults to ``"cpu"``.
    """

    count: torch.Tensor
    gram: torch.Tensor
    cross: torch.Tensor
    square: torch.Tensor
    evidence: torch.Tensor
    noise: torch.Tensor
    fit_mean: torch.Tensor
    joint_work: torch.Tensor  # work buffers, not state
    gram_store: torch.Tensor
    fit_variance: torch.Tensor

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        *,
        zeta: float = 1e-9,
        likelihood: LikelihoodMode = "ess",
        temperature: float = 1.0,
        hard_counts: bool = False,
        num_features: int = 256,
        lengthscale: float | None = None,
        prior_precision: float | None = None,
        min_sigma: float = 0.05,
        noise_dof: float | None = 4.0,
        resolution: float = 0.15,
        target_spread: float | None = None,
        resolution_clusters: int = 3,
        distance: DistanceRule = "shared",
        candidates: int = 64,
        normalise: bool = True,
        generator: torch.Generator | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(in_dim, out_dim, zeta=zeta, likelihood=likelihood,
                         temperature=temperature, hard_counts=hard_counts, normalise=normalise,
                         device=device)  # fmt: skip
        check_settings(lengthscale=lengthscale, prior_precision=prior_precision,
                       min_sigma=min_sigma, noise_dof=noise_dof, num_features=num_features,
                       resolution=resolution, resolution_clusters=resolution_clusters,
                       target_spread=target_spread, distance=distance, candidates=candidates,
                       automatic=False)  # fmt: skip
        self.resolution = float(resolution)
        self.target_spread = None if target_spread is None else float(target_spread)
        self.resolution_clusters = int(resolution_clusters)
        self.distance_rule: DistanceRule = distance
        self.candidates = int(candidates)
        self.choose_lengthscale = lengthscale is None
        self.choose_precision = prior_precision is None
        self.prior_precision = 1.0 if prior_precision is None else float(prior_precision)
        self.min_sigma = float(min_sigma)
        # Student-t with infinite degrees of freedom is the Gaussian: both spell it
        dof = None if noise_dof is None else float(noise_dof)
        self.noise_dof = None if dof is None or math.isinf(dof) else dof
        generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.features = RandomFeatures(
            in_dim, num_features, 1.0 if lengthscale is None else lengthscale, generator=generator
        )
        self._register_statistics(self.features.out_dim, self.out_dim)
        self.to(self.device)

    def _register_statistics(self, f: int, d: int) -> None:
        """The per-cluster statistics, empty: ``f`` features, ``d`` outputs."""
        f64 = torch.float64
        self.register_buffer("count", torch.zeros(0, dtype=f64))
        self.register_buffer("gram", torch.zeros(0, f, f, dtype=f64))
        self.register_buffer("cross", torch.zeros(0, f, d, dtype=f64))
        self.register_buffer("square", torch.zeros(0, d, dtype=f64))
        # each cluster's log marginal likelihood of its own statistics, kept with them
        self.register_buffer("evidence", torch.zeros(0, dtype=f64))
        # each cluster's posterior-mean noise std (normalised units, mean over outputs)
        self.register_buffer("noise", torch.zeros(0, dtype=f64))
        # each cluster's posterior-mean weights and noise variance (the per-step series of "ess")
        self.register_buffer("fit_mean", torch.zeros(0, f, d, dtype=f64))
        self.register_buffer("fit_variance", torch.zeros(0, d, dtype=f64))
        self.register_buffer("joint_work", torch.zeros(0, f, f, dtype=f64), persistent=False)
        self.register_buffer("gram_store", torch.zeros(0, f, f, dtype=f64), persistent=False)

    @property
    def num_clusters(self) -> int:
        return int(self.count.numel())

    def _in_spread_units(self, squared: torch.Tensor) -> torch.Tensor:
        """``squared`` ``[..., D]``, squared differences in normalised target units, in units
        of :attr:`target_spread` (unchanged without one): each output times ``(std /
        spread)^2``, its first-period standard deviation over the spread."""
        if self.target_spread is None:
            return squared
        ratio = self.y_norm.std.to(squared) / self.target_spread
        return squared * ratio.pow(2)

    def settings(self) -> dict[str, Any]:
        """:meth:`MixtureBase.settings`, and the family's own: the lengthscale and prior
        precision (chosen by the first period's evidence where not given), the noise's degrees
        of freedom (``None``: Gaussian), the resolution as given and as the next period is
        judged at, and ``target_spread``, what the resolution is a fraction of (``None``: the
        first period's spread, ``target_std``)."""
        decided = self.prior.periods_seen > 0
        lengthscale = float(self.features.lengthscale)
        return {
            **super().settings(),
            "num_features": self.features.num_features,
            "lengthscale": lengthscale if decided or not self.choose_lengthscale else None,
            "prior_precision": (
                self.prior_precision if decided or not self.choose_precision else None
            ),
            "noise_dof": self.noise_dof,
            "min_sigma": self.min_sigma,
            "resolution": self.resolution,
            "resolution_clusters": self.resolution_clusters,
            # rounded: a product such as 0.15 * 6 / 3 reads 0.8999999999999999 unrounded
            "effective_resolution": round(self.effective_resolution, 12),
            "distance": self.distance_rule,
            "candidates": self.candidates,
            "target_spread": self.target_spread,
        }

    @property
    def effective_resolution(self) -> float:
        """The resolution the next period is judged at: ``resolution``, times ``L / L0`` once the
        library holds more than ``L0 = resolution_clusters`` clusters (when that is set)."""
        grown = self.num_clusters / self.resolution_clusters if self.resolution_clusters else 1.0
        return self.resolution * max(1.0, grown)

    # ------------------------------------------------------------------------------ evidence
    def _design(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Phi, Y)``: the features of the normalised inputs and the normalised targets."""
        return self.features(self.x_norm(x)), self.y_norm(y).to(torch.float64)

    def _robust_weights(self, phi: torch.Tensor, yn: torch.Tensor) -> torch.Tensor | None:
        """Each sample's precision weight under Student-t noise with ``noise_dof`` degrees of
        freedom (:func:`~llirl.mixture.regression.student_t_weights`), ``None`` for Gaussian
        noise. The weights are kept for the period: every cluster and the new one are judged on
        the same weighted data, and the M-step adds the same weighted statistics (``sum log w``,
        the one term of the marginal the weights add, is the same for every cluster and left
        out)."""
        if self.noise_dof is None:
            return None
        return student_t_weights(phi, yn, self.noise_dof, self.prior_precision, self.min_sigma)

    @overload
    def log_marginal(
        self, n: torch.Tensor, gram: torch.Tensor, cross: torch.Tensor, square: torch.Tensor
    ) -> torch.Tensor: ...

    @overload
    def log_marginal(
        self,
        n: torch.Tensor,
        gram: torch.Tensor,
        cross: torch.Tensor,
        square: torch.Tensor,
        *,
        with_noise: Literal[True],
    ) -> tuple[torch.Tensor, torch.Tensor]: ...

    def log_marginal(
        self,
        n: torch.Tensor,
        gram: torch.Tensor,
        cross: torch.Tensor,
        square: torch.Tensor,
        *,
        with_noise: bool = False,
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """The log marginal likelihood of data with these statistics under this mixture's
        prior (:func:`~llirl.mixture.regression.evidence`), summed over outputs, batched over
        leading dimensions (``n [...]``, ``gram [..., F, F]``, ...). With ``with_noise``, also
        the posterior-mean noise std ``sqrt(b_n / a_n)`` averaged over outputs.
        """
        evidence, _, variance = self._posterior(n, gram, cross, square)
        if with_noise:
            return evidence, variance.mean(-1).sqrt()
        return evidence

    def _posterior(
        self,
        n: torch.Tensor,
        gram: torch.Tensor,
        cross: torch.Tensor,
        square: torch.Tensor,
        *,
        scratch: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:func:`~llirl.mixture.regression.posterior` under this mixture's prior."""
        return posterior(n, gram, cross, square, self.prior_precision, self.min_sigma,
                         scratch=scratch)  # fmt: skip

    def _candidates(self, screen: torch.Tensor | None) -> slice | torch.Tensor:
        """The clusters whose joint statistics are factored this period: all of them, or past
        ``candidates`` clusters the nearest by the fits' distance ``screen`` (sorted; ``None``
        where it was not needed, :meth:`_judge`)."""
        if screen is not None and 0 < self.candidates < self.num_clusters:
            return torch.topk(screen, self.candidates, largest=False).indices.sort().values
        return slice(None)

    def _joint(
        self, stats: tuple[torch.Tensor, ...], keep: slice | torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log p(D | cluster l) [L], joint posterior-mean weights [K, F, D])``: each kept
        cluster's predictive of the period (its statistics with the period's against its own;
        the others' is ``-inf``) and the weights of the one model fitted to both, from one
        Cholesky factor per kept cluster."""
        n, gram, cross, square = stats
        joint_gram = self._scratch(self.num_clusters if isinstance(keep, slice) else len(keep))
        torch.add(self.gram[keep], gram, out=joint_gram)
        joint, mean, _ = self._posterior(self.count[keep] + n, joint_gram, self.cross[keep] + cross,
                                         self.square[keep] + square, scratch=True)  # fmt: skip
        raw = joint - self.evidence[keep]
        if not isinstance(keep, slice):
            raw = raw.new_full((self.num_clusters,), -math.inf).index_copy(0, keep, raw)
        return raw, mean

    def _scratch(self, clusters: int) -> torch.Tensor:
        """A ``[clusters, F, F]`` work buffer for the joint statistics, kept between periods
        (grown by half again when too small): a fresh one each period costs more than the
        addition that fills it."""
        if self.joint_work.shape[0] < clusters:
            size = max(clusters, (3 * self.joint_work.shape[0]) // 2)
            self.joint_work = self.gram.new_empty(size, *self.gram.shape[1:])
        return self.joint_work[:clusters]

    def _scale(self, num_samples: int, episodes: torch.Tensor | None) -> float:
        """The factor turning a log predictive over samples into the ``sum``, ``mean`` or
        ``episode`` units."""
        if self.likelihood_mode == "sum":
            return 1.0
        if self.likelihood_mode == "mean":
            return self.temperature / num_samples
        episodes_seen = 1 if episodes is None else int(torch.unique(episodes).numel())
        return episodes_seen / num_samples

    def _per_sample(
        self,
        phi: torch.Tensor,
        yn: torch.Tensor,
        own: tuple[torch.Tensor, torch.Tensor],
        weight: torch.Tensor | None,
    ) -> torch.Tensor:
        """``[L + 1, N]``: each sample's log density under each cluster's posterior (kept with
        its statistics) and under the period's own fit ``own`` (the new cluster after this
        data), Gaussian with the posterior-mean weights and noise. Only their correlation
        along the trajectories is used."""
        own_mean, own_variance = own
        mean = torch.cat([self.fit_mean, own_mean.unsqueeze(0)])  # [L + 1, F, D]
        variance = torch.cat([self.fit_variance, own_variance.unsqueeze(0)]).unsqueeze(1)
        error = yn.unsqueeze(0) - torch.einsum("nf,lfd->lnd", phi, mean)
        squared = error.pow(2) if weight is None else error.pow(2) * weight.view(1, -1, 1)
        return -0.5 * (squared / variance + torch.log(variance)).sum(-1)

    def _in_units(
        self,
        predictive: tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]],
        phi: torch.Tensor,
        yn: torch.Tensor,
        episodes: torch.Tensor | None,
        weight: torch.Tensor | None,
    ) -> tuple[torch.Tensor, list[float] | None]:
        """The log predictives ``[L + 1]`` (:meth:`_joint`'s, then the new cluster's) in the
        configured units, and with ``likelihood="ess"`` the integrated autocorrelation times
        measured.

        ``"ess"``: each cluster's evidence against the new one, ``raw_l - raw_new``, is a sum of
        per-step log-likelihood ratios; the integrated autocorrelation time ``tau_l`` of each
        such series along the trajectories (and of the new cluster's own per-step log
        densities) is measured, and every entry is divided by the largest: the period's data
        count as ``N / tau`` independent steps, whatever the episode boundaries. One factor for
        all entries keeps the posterior a tempered posterior (the likelihood to the power
        ``1 / tau``), coherent between every pair of clusters, and the most correlated series
        sets it: with a per-entry factor a revisit whose ratio to the true cluster happens to
        look less correlated lost to a new cluster (measured: 3 of 6 seeds of four recurring
        goal sites split a site at zeta 1e-30, against none).
        """
        raw, own = predictive
        if self.likelihood_mode != "ess":
            return raw * self._scale(phi.shape[0], episodes), None
        per_sample = self._per_sample(phi, yn, own, weight)
        ratios = per_sample[:-1] - per_sample[-1:]
        times = integrated_time(torch.cat([ratios, per_sample[-1:]]), episodes)
        return raw / times.max(), times.tolist()

    def fit_distance(self, gram: torch.Tensor, own_mean: torch.Tensor) -> torch.Tensor:
        """``[L]``: how far the period's environment lies from each cluster's, in normalised
        target units (of :attr:`target_spread` where one is set): the root mean square, over
        the explored inputs, of the difference between the cluster's posterior-mean function
        and the period's own fit, on the output where it is largest (a change that moves one
        output of many is not diluted by the others).

        The mean over a set of inputs comes exactly from its Gram matrix (``G = sum w phi
        phi^T``, whose constant entry is the samples' total weight): ``tr(Delta^T G Delta) /
        G[0, 0]`` for the weight difference ``Delta``. It is taken over the period's inputs and
        over the cluster's, and the smaller kept: each fit is trusted where it has data, so a
        revisit explored elsewhere than before, where one of the two extrapolates, is not, for
        that, another environment, while a real difference shows on both.

        Args:
            gram: the period's (weighted) Gram matrix ``[F, F]``.
            own_mean: the period's own posterior-mean weights ``[F, D]``.
        """
        if not self.num_clusters:
            return gram.new_zeros(0)
        delta = self.fit_mean - own_mean  # [L, F, D]
        on_period = (delta * (gram @ delta)).sum(-2) / gram[0, 0].clamp_min(1e-12)
        on_cluster = (delta * (self.gram @ delta)).sum(-2)
        on_cluster = on_cluster / self.gram[:, 0, 0].clamp_min(1e-12).unsqueeze(-1)
        squared = torch.minimum(on_period, on_cluster).clamp_min(0)  # [L, D]
        return self._in_spread_units(squared).amax(-1).sqrt()

    def joint_distance(
        self,
        stats: tuple[torch.Tensor, ...],
        own_mean: torch.Tensor,
        joint_mean: torch.Tensor,
        keep: slice | torch.Tensor,
    ) -> torch.Tensor:
        """``[L]``: how far the period's environment lies from each kept cluster's (the others:
        ``inf``), in normalised target units (of :attr:`target_spread` where one is set),
        read from the one model fitted to both.

        Where two environments are one, a common model fits both as well as their own fits do;
        where they differ, it misfits each by part of the difference. Its excess squared error
        over the period's own fit on the period's inputs, ``e_p = Delta_p^T G_p Delta_p`` with
        ``Delta_p`` the joint weights minus the period's, plus the same over the cluster's
        fit on the cluster's inputs, ``e_c``, is the between-group sum of squares of a two-
        sample comparison: ``(e_p + e_c) (1 / n_p + 1 / n_c)`` is the squared difference of two
        functions a constant apart, whatever the two sample sizes (``n``: the summed sample
        weights, the Gram matrices' constant entry). Taken on the output where it is largest.

        Unlike :meth:`fit_distance`, nothing here extrapolates: two explorations of one
        environment that cover different inputs give two fits that part where either has no
        data, but one common fit that fits both. ``G_c Delta_c`` comes from the normal
        equations, ``(G_c + G_p + alpha) m_j = C_c + C_p`` and ``(G_c + alpha) m_c = C_c``:
        ``G_c Delta_c = C_p - G_p m_j - alpha Delta_c``, without the cluster's Gram matrix.

        Args:
            stats: the period's (weighted) statistics ``(n, G_p, C_p, S_p)``.
            own_mean: the period's own posterior-mean weights ``[F, D]``.
            joint_mean: the joint posterior-mean weights of the kept clusters ``[K, F, D]``.
            keep: which clusters ``joint_mean`` is of (:meth:`_candidates`).
        """
        _, gram, cross, _ = stats
        fitted = torch.matmul(gram, joint_mean)  # G_p m_j [K, F, D]
        on_period = (joint_mean - own_mean) * (fitted - gram @ own_mean)
        delta = joint_mean - self.fit_mean[keep]
        on_cluster = delta * (cross - fitted - self.prior_precision * delta)
        excess = (on_period.sum(-2) + on_cluster.sum(-2)).clamp_min(0)  # [K, D]
        samples = self.gram[keep, 0, 0].clamp_min(1e-12).unsqueeze(-1)
        scale = 1.0 / gram[0, 0].clamp_min(1e-12) + 1.0 / samples
        kept = self._in_spread_units(excess * scale).amax(-1).sqrt()
        if isinstance(keep, slice):
            return kept
        return kept.new_full((self.num_clusters,), math.inf).index_copy(0, keep, kept)

    def overlap(self, gram: torch.Tensor) -> torch.Tensor:
        """``[L]``: how much of their inputs the period's exploration and each cluster's
        share, in ``(0, 1]``: the cosine of the two input distributions' mean embeddings in the
        random Fourier features (``mu = G[0, waves] / G[0, 0]``, the constant row of each Gram
        matrix over its total weight), so ``mu_p . mu_c`` is the mean kernel between the two
        explorations' inputs at the model's own lengthscale. 1 for one distribution, about
        the shared part's share of the mass for two that share a part and differ elsewhere.
        Without random features (a linear model) the inputs say nothing of it: 1. A product
        per cluster, read from the statistics kept.

        Args:
            gram: the period's (weighted) Gram matrix ``[F, F]``.
        """
        waves = 1 + self.in_dim
        if self.features.num_features == 0:
            return gram.new_ones(self.num_clusters)
        period = gram[0, waves:] / gram[0, 0].clamp_min(1e-12)
        cluster = self.gram[:, 0, waves:] / self.gram[:, 0, :1].clamp_min(1e-12)
        norms = (period.pow(2).sum() * cluster.pow(2).sum(-1)).sqrt().clamp_min(1e-12)
        return ((cluster @ period) / norms).clamp(MIN_OVERLAP, 1.0)

    @staticmethod
    def _coarsened(distance: torch.Tensor) -> torch.Tensor:
        """``[L + 1]``: the coarsened log-likelihoods, ``-k / 2 (d_l / r)^2`` for each cluster at
        ``d_l / r = distance [L]`` (:meth:`distance` over the resolution) and ``-k / 2`` for a
        new one, with ``k =`` :data:`RESOLUTION_SAMPLES`: the period lies within the resolution
        of some cluster, and joins the nearest (the CRP's prior moves the line by a few percent
        of ``r``); the evidence of a period is bounded, whatever its number of steps."""
        scores = torch.cat([distance.pow(2), distance.new_ones(1)])
        return -0.5 * RESOLUTION_SAMPLES * scores

    def _judge(
        self,
        stats: tuple[torch.Tensor, ...],
        phi: torch.Tensor,
        yn: torch.Tensor,
        episodes: torch.Tensor | None,
        weight: torch.Tensor | None,
    ) -> tuple[torch.Tensor, list[float] | None, torch.Tensor | None]:
        """``(log-likelihoods [L + 1], integrated times or None, distances / r [L] or None)``.

        Without a resolution: the exact evidence in the configured units. With one: the exact
        evidence where no cluster lies within the resolution, the coarsened evidence
        (:meth:`_coarsened`) where one does: whatever the exact evidence says, a difference
        smaller than the resolution is not another environment; above it, the exact evidence
        judges as before. (The posterior's prior is added by the caller.)
        """
        n, gram, cross, square = stats
        new, own_mean, own_variance = self._posterior(n, gram, cross, square)
        resolution = self.effective_resolution
        if not self.num_clusters:
            exact, times = self._in_units((new.view(1), (own_mean, own_variance)), phi, yn,
                                          episodes, weight)  # fmt: skip
            return exact, times, (gram.new_zeros(0) if resolution > 0 else None)
        by_fits = resolution > 0 and self.distance_rule == "fits"
        # the fits' distance: the rule's own, or the screen of the candidates
        screened = by_fits or 0 < self.candidates < self.num_clusters
        screen = self.fit_distance(gram, own_mean) if screened else None
        keep = self._candidates(screen)
        joint: tuple[torch.Tensor, torch.Tensor] | None = None
        distance = screen
        if resolution > 0 and not by_fits:
            joint = self._joint(stats, keep)
            distance = self.joint_distance(stats, own_mean, joint[1], keep)
            if self.distance_rule == "shared":
                distance = distance / self.overlap(gram).sqrt()
        scaled = distance / resolution if distance is not None and resolution > 0 else None
        if scaled is not None and bool((scaled <= 1.0).any()):
            # the coarsened evidence decides: the exact one and its effective-sample
            # correction are not needed
            return self._coarsened(scaled), None, scaled
        raw = (joint if joint is not None else self._joint(stats, keep))[0]
        predictive = (torch.cat([raw, new.view(1)]), (own_mean, own_variance))
        exact, times = self._in_units(predictive, phi, yn, episodes, weight)
        return exact, times, scaled

    @torch.no_grad()
    def log_likelihood(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The predictive log-likelihood of ``(X, Y)`` under each existing cluster, ``[L]``, in
        the configured units; changes nothing."""
        x, y, episodes = check_batch(x, y, episodes, self.in_dim, self.out_dim, self.device)
        phi, yn = self._design(x, y)
        weight = self._robust_weights(phi, yn)
        stats = sums(phi, yn, weight)
        log_lik, _, _ = self._judge(stats, phi, yn, episodes, weight)
        return log_lik[: self.num_clusters]

    def noise_std(self) -> torch.Tensor:
        """Each cluster's posterior-mean noise std, averaged over outputs (normalised units)."""
        return self.noise.clone()

    def _choose_hyperparameters(self, x: torch.Tensor, y: torch.Tensor) -> None:
        """Empirical Bayes on the first period: the lengthscale and prior precision that were
        not given are set to the grid values of the largest marginal likelihood
        (:func:`~llirl.mixture.regression.choose_hyperparameters`)."""
        if not (self.choose_lengthscale or self.choose_precision):
            return
        lengthscales = (
            LENGTHSCALES if self.choose_lengthscale else (float(self.features.lengthscale),)
        )
        precisions = PRIOR_PRECISIONS if self.choose_precision else (self.prior_precision,)
        zn, yn = self.x_norm(x), self.y_norm(y).to(torch.float64)
        _, self.prior_precision = choose_hyperparameters(self.features, zn, yn, lengthscales,
                                                         precisions, self.min_sigma)  # fmt: skip

    # -------------------------------------------------------------------------- inference
    @torch.no_grad()
    def infer(
        self, x: torch.Tensor, y: torch.Tensor, episodes: torch.Tensor | None = None
    ) -> InferenceResult:
        """Algorithm 1, lines 3-17, for one period: the posterior over the clusters and a new
        one, expansion when the new one is the most probable, the exact posterior-weighted
        update of every cluster (the M-step), and the CRP counts.

        Args:
            x: the period's inputs ``[N, in_dim]``.
            y: the period's targets ``[N, out_dim]``.
            episodes: the episode of each sample ``[N]`` (for ``likelihood="episode"``; without
                it the batch counts as one episode).

        Returns:
            The prior, likelihoods, posteriors, expansion and chosen cluster (0-based).
        """
        x, y, episodes = check_batch(x, y, episodes, self.in_dim, self.out_dim, self.device)
        first = self.prior.periods_seen == 0
        self.x_norm.fit(x)
        self.y_norm.fit(y)
        if first:
            self._choose_hyperparameters(x, y)
        phi, yn = self._design(x, y)
        weight = self._robust_weights(phi, yn)
        stats = sums(phi, yn, weight)
        old = self.num_clusters
        log_prior = self.prior.log_prior()
        log_lik, times, distance = self._judge(stats, phi, yn, episodes, weight)
        initial_log = torch.log_softmax(log_lik + log_prior, dim=0)
        if not bool(torch.isfinite(initial_log).any()):
            raise NumericalError("environment-model posterior")
        expanded = int(initial_log.argmax()) == old
        if expanded:
            self._open_cluster()
            posterior = self.posterior(log_lik, log_prior)
        else:
            posterior = self.posterior(log_lik[:old], log_prior[:old])
        if not bool(torch.isfinite(posterior).all()):
            raise NumericalError("environment-model posterior")
        self._m_step(stats, posterior)
        cluster = int(posterior.argmax())
        self.prior.observe(posterior)
        kept = log_lik[: self.num_clusters]
        return InferenceResult(
            log_prior=log_prior.tolist(),
            log_likelihood=log_lik.tolist(),
            initial_log_posterior=initial_log.tolist(),
            initial_posterior=initial_log.exp().tolist(),
            expanded=expanded,
            posterior=posterior.tolist(),
            updated_log_likelihood=kept.tolist(),
            cluster=cluster,
            num_clusters=self.num_clusters,
            em_steps=1,
            num_samples=int(x.shape[0]),
            noise_std=self.noise_std().tolist(),
            integrated_time=times,
            distance=None if distance is None else distance.tolist(),
        )

    @torch.no_grad()
    def absorb(self, x: torch.Tensor, y: torch.Tensor, cluster: int) -> None:
        """Adds data known to come from ``cluster`` (more exploration of the environment it was
        inferred for) to its statistics, with the same noise weights as :meth:`infer`; the CRP
        counts are left as they are."""
        if not 0 <= cluster < self.num_clusters:
            raise ValueError(f"cluster must be in [0, {self.num_clusters}), got {cluster}")
        x, y, _ = check_batch(x, y, None, self.in_dim, self.out_dim, self.device)
        phi, yn = self._design(x, y)
        stats = sums(phi, yn, self._robust_weights(phi, yn))
        posterior = self.count.new_zeros(self.num_clusters)
        posterior[cluster] = 1.0
        self._m_step(stats, posterior)

    def _open_cluster(self) -> None:
        """Appends an empty cluster (the prior) to every statistic."""
        self.gram = self._grown_gram()
        self.count = torch.cat([self.count, self.count.new_zeros(1)])
        self.cross = torch.cat([self.cross, self.cross.new_zeros(1, *self.cross.shape[1:])])
        self.square = torch.cat([self.square, self.square.new_zeros(1, self.out_dim)])
        self.evidence = torch.cat([self.evidence, self.evidence.new_zeros(1)])
        self.noise = torch.cat([self.noise, self.noise.new_zeros(1)])
        self.fit_mean = torch.cat(
            [self.fit_mean, self.fit_mean.new_zeros(1, *self.fit_mean.shape[1:])]
        )
        self.fit_variance = torch.cat(
            [self.fit_variance, self.fit_variance.new_ones(1, self.out_dim)]
        )

    def _grown_gram(self) -> torch.Tensor:
        """``gram`` with one more (zero) cluster, as a view of ``gram_store``, which grows by
        half again when full: the Gram matrices are most of the mixture's memory (``L F^2``
        floats), and copying them all for every new cluster cost more than the inference's
        additions."""
        clusters, store = self.num_clusters, self.gram_store
        backed = store.numel() > 0 and self.gram.data_ptr() == store.data_ptr()
        if not backed or store.shape[0] <= clusters:
            size = max(clusters + 1, (3 * clusters) // 2)
            store = self.gram.new_zeros(size, *self.gram.shape[1:])
            store[:clusters] = self.gram
            self.gram_store = store
        else:
            store[clusters].zero_()
        return store[: clusters + 1]

    def _save_to_state_dict(self, destination: Any, prefix: str, keep_vars: bool) -> None:
        super()._save_to_state_dict(destination, prefix, keep_vars)
        if not keep_vars:  # a view of gram_store: saved as its own tensor, without spare room
            destination[prefix + "gram"] = destination[prefix + "gram"].clone()
        # keep_vars: the live tensors, the Gram matrices a view of the store (a run's
        # checkpoint reads the view's bytes only; the copy cost ~0.1 s a save at 178 clusters)

    def _m_step(self, stats: tuple[torch.Tensor, ...], posterior: torch.Tensor) -> None:
        """The period's statistics, weighted by the posterior, join every cluster's (clusters
        below MIN_POSTERIOR are left as they are, as the MLP mixture leaves them)."""
        n, gram, cross, square = stats
        w = posterior.to(self.count)
        active = torch.nonzero(w >= MIN_POSTERIOR).flatten()
        for i in active.tolist():
            self.count[i] += w[i] * n
            self.gram[i] += w[i] * gram
            self.cross[i] += w[i] * cross
            self.square[i] += w[i] * square
        evidence, mean, variance = self._posterior(
            self.count[active], self.gram[active], self.cross[active], self.square[active]
        )
        self.evidence[active], self.noise[active] = evidence, variance.mean(-1).sqrt()
        self.fit_mean[active], self.fit_variance[active] = mean, variance

    # ------------------------------------------------------------------------------ state
    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        sized_by_clusters = ("count", "gram", "cross", "square", "evidence", "noise",
                             "fit_mean", "fit_variance")  # fmt: skip
        for name in sized_by_clusters:
            if prefix + name in state_dict:
                setattr(self, name, state_dict[prefix + name].clone())
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def get_extra_state(self) -> dict[str, Any]:
        return {"num_clusters": self.num_clusters, "prior_precision": self.prior_precision}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.prior_precision = float(state["prior_precision"])


__all__ = ["EnvModelMixture"]
