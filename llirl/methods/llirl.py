"""LLIRL: a library of (policy, environment model) pairs clustered online (Algorithm 1).

At each period the agent explores with a uniform policy, infers which environment cluster the
data comes from with the :class:`~llirl.mixture.EnvModelMixture` (CRP prior, online EM, a new
cluster when the data calls for it), starts from that cluster's policy, trains it on the period,
and writes it back. The period-start and period-end steps are the two trainer hooks of
:mod:`llirl.methods.llirl_hooks`; this class builds them from the run's pieces and reports the
clusters.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from torchrl.trainers import TrainerHookBase

from llirl.choices import (
    EXPLORE_MODES,
    MIXTURES,
    START_MODES,
    CandidateInit,
    ExploreMode,
    LikelihoodMode,
    MixtureKind,
    StartMode,
)
from llirl.collectors.episodes import EpisodeCollector
from llirl.methods.base import LifelongMethod
from llirl.methods.library import PolicyLibrary
from llirl.methods.llirl_hooks import (
    ClusterInferenceHook,
    NewPolicyInit,
    PolicyComparison,
    PolicyWriteBackHook,
)
from llirl.mixture.conjugate import ConjugateEnvMixture
from llirl.mixture.mixture import EnvModelMixture, InferenceResult
from llirl.mixture.models import MODEL_KINDS, output_dim
from llirl.policies.exploration import ExplorationPolicy
from llirl.policies.gaussian import UniformPolicy
from llirl.seeding import make_generator
from llirl.trainer import metrics as names

if TYPE_CHECKING:
    from llirl.trainer.lifelong import LifelongRun

RECORDS_FILE = "clusters.jsonl"


class LLIRL(LifelongMethod):
    """Lifelong incremental RL with online Bayesian inference.

    Keyword Args:
        zeta: CRP concentration. Defaults to ``1e-9``.
        mixture: the environment models: ``"conjugate"`` (Bayesian linear regression on random
            features, exact online posterior; :class:`ConjugateEnvMixture`) or ``"mlp"`` (the
            paper's MLPs trained by EM; :class:`EnvModelMixture`). Defaults to ``"conjugate"``.
        num_features, lengthscale, prior_precision: the conjugate models' random features and
            weight prior (see :class:`ConjugateEnvMixture`).
        window: ``h``, consecutive steps per environment-model sample. Defaults to ``1``.
        sigma: the MLP models' constant Gaussian standard deviation. Defaults to ``0.25``.
        min_sigma: the conjugate models' prior guess of the noise std, in normalised units.
            Defaults to ``0.05``.
        normalise: environment models on normalised inputs and targets. Defaults to ``True``.
        likelihood: ``"episode"`` (one unit of evidence per episode), ``"sum"`` (eq. 11) or
            ``"mean"`` (times ``temperature``). Defaults to ``"episode"``.
        temperature: scale of the ``"mean"`` log-likelihood. Defaults to ``1.0``.
        hard_counts: CRP counts of assignments rather than posterior sums. Defaults to ``False``.
        model: environment-model form (``g1``/``g2``/``g3``); ``None`` takes the env config's.
        model_hidden: hidden sizes of the environment models. Defaults to ``(200, 200)``.
        model_lr: ``beta``. Defaults to ``1e-3``.
        model_optimizer: ``"adam"`` or ``"sgd"``. Defaults to ``"adam"``.
        model_batch_size, model_epochs: minibatch size and passes of one M-step.
        em_steps, em_tol: the EM budget and its stopping tolerance on the posterior.
        candidate_init: ``"random"`` or ``"copy_best"``.
        candidate_fit_epochs: passes fitting the candidate to part of the data before the
            expansion test (``0``: the test uses the candidate as initialised).
        holdout: fraction of the exploration episodes held out for the expansion test.
        explore_episodes: exploration batches (of ``m`` episodes) per period; ``None`` (the
            default) takes the environment config's ``explore_episodes`` (1 on navigation, 3 on
            locomotion, as in the authors' scripts).
        explore: the behaviour policy of the exploration: ``"uniform"`` (the paper),
            ``"policy"`` (the policy trained last) or ``"mixed"`` (half the episodes each).
        new_policy_init: ``"from_best"``, ``"from_last"`` or ``"random"``.
        start: ``"cluster"`` (the paper: every period starts from the chosen cluster's policy)
            or ``"compare"`` (one batch with it and one with the policy trained last; the period
            starts from the better; see :class:`PolicyComparison`). Defaults to ``"compare"``.
        keep_optimizer_state: keep the learner's optimiser state per cluster.
    """

    name = "llirl"

    def __init__(
        self,
        *,
        zeta: float = 1e-9,
        mixture: MixtureKind = "conjugate",
        num_features: int = 256,
        lengthscale: float | None = None,
        prior_precision: float | None = None,
        window: int = 1,
        sigma: float = 0.25,
        min_sigma: float = 0.05,
        normalise: bool = True,
        likelihood: LikelihoodMode = "episode",
        temperature: float = 1.0,
        hard_counts: bool = False,
        model: str | None = None,
        model_hidden: Sequence[int] = (200, 200),
        model_lr: float = 1e-3,
        model_optimizer: str = "adam",
        model_batch_size: int = 32,
        model_epochs: int = 1,
        em_steps: int = 5,
        em_tol: float = 1e-3,
        candidate_init: CandidateInit = "random",
        candidate_fit_epochs: int = 1,
        holdout: float = 0.5,
        explore_episodes: int | None = None,
        explore: ExploreMode = "uniform",
        new_policy_init: NewPolicyInit = "from_best",
        start: StartMode = "compare",
        keep_optimizer_state: bool = True,
    ) -> None:
        super().__init__()
        if model is not None and model not in MODEL_KINDS:
            raise ValueError(f"model must be one of {MODEL_KINDS} or null, got {model!r}")
        if mixture not in MIXTURES:
            raise ValueError(f"mixture must be one of {MIXTURES}, got {mixture!r}")
        if start not in START_MODES:
            raise ValueError(f"start must be one of {START_MODES}, got {start!r}")
        if explore not in EXPLORE_MODES:
            raise ValueError(f"explore must be one of {EXPLORE_MODES}, got {explore!r}")
        self.mixture_kwargs: dict[str, Any] = {
            "zeta": float(zeta),
            "sigma": float(sigma),
            "normalise": bool(normalise),
            "likelihood": likelihood,
            "temperature": float(temperature),
            "hard_counts": bool(hard_counts),
            "model_lr": float(model_lr),
            "model_optimizer": model_optimizer,
            "model_batch_size": int(model_batch_size),
            "model_epochs": int(model_epochs),
            "em_steps": int(em_steps),
            "em_tol": float(em_tol),
            "candidate_init": candidate_init,
            "candidate_fit_epochs": int(candidate_fit_epochs),
            "holdout": float(holdout),
            "hidden": tuple(model_hidden),
        }
        self.mixture_kind = mixture
        self.conjugate_kwargs: dict[str, Any] = {
            "zeta": float(zeta),
            "likelihood": likelihood,
            "temperature": float(temperature),
            "hard_counts": bool(hard_counts),
            "num_features": int(num_features),
            "lengthscale": None if lengthscale is None else float(lengthscale),
            "prior_precision": None if prior_precision is None else float(prior_precision),
            "min_sigma": float(min_sigma),
            "normalise": bool(normalise),
        }
        self.window = int(window)
        self.model = model
        self.explore_episodes = None if explore_episodes is None else int(explore_episodes)
        self.explore = explore
        self.new_policy_init = new_policy_init
        self.start = start
        self.keep_optimizer_state = bool(keep_optimizer_state)
        self.records: list[dict[str, Any]] = []

    def setup(self, run: LifelongRun) -> None:
        super().setup(run)
        env = run.base_env
        kind = self.model or str(run.cfg.env.model)
        if kind not in MODEL_KINDS:
            raise ValueError(f"env.model must be one of {MODEL_KINDS}, got {kind!r}")
        self.kind = kind
        if self.explore_episodes is None:
            self.explore_episodes = int(run.cfg.env.get("explore_episodes", 1))
        seed = int(run.cfg.seed)
        dims = (
            self.window * (env.obs_dim + env.act_dim),
            self.window * output_dim(kind, env.obs_dim),
        )
        models = make_generator(seed, "models")
        self.mixture: EnvModelMixture | ConjugateEnvMixture
        if self.mixture_kind == "conjugate":
            self.mixture = ConjugateEnvMixture(
                *dims, generator=models, device=env.device, **self.conjugate_kwargs
            )
        else:
            self.mixture = EnvModelMixture(
                *dims, generator=models, device=env.device, **self.mixture_kwargs
            )
        self.library = PolicyLibrary(keep_optimizer_state=self.keep_optimizer_state)
        uniform = UniformPolicy(
            env.action_low, env.action_high, env.act_dim, generator=run.generators["explore"]
        )
        behaviour = ExplorationPolicy(
            uniform, run.actor, mode=self.explore, generator=run.generators["explore"]
        )
        explorer = EpisodeCollector(run.env, behaviour)
        self.inference = ClusterInferenceHook(
            self.mixture,
            self.library,
            run.actor,
            explorer,
            model=kind,
            window=self.window,
            explore_batches=self.explore_episodes,
            new_policy_init=self.new_policy_init,
            action_bounds=(float(env.action_low), float(env.action_high)),
            comparison=None
            if self.start == "cluster"
            else PolicyComparison(
                run.env, run.actor, generator=make_generator(seed, "compare", env.device)
            ),
            optimizer=run.optimizer,
            state=run.state,
            generator=make_generator(seed, "library", env.device),
            on_result=self._record,
        )
        self.write_back = PolicyWriteBackHook(self.library, run.actor, run.optimizer)

    def hooks(self) -> list[TrainerHookBase]:
        return [self.inference, self.write_back]

    def _record(self, period: int, result: InferenceResult, record: dict[str, Any]) -> None:
        run = self.run
        self.records.append(record)
        with open(run.run_dir / RECORDS_FILE, "a") as f:
            f.write(json.dumps(record) + "\n")
        if run.logger is not None:
            metrics = {
                names.LIFELONG_NUM_CLUSTERS: float(result.num_clusters),
                names.LIFELONG_CLUSTER: float(result.cluster + 1),
                names.LIFELONG_POSTERIOR: float(result.posterior[result.cluster]),
                names.TIME_INFERENCE: float(record["inference_s"]),
            }
            run.logger.log_metrics(metrics, step=names.period_step(period, run.state.iterations))

    def state_dict(self) -> dict[str, Any]:
        return {
            "mixture": self.mixture.state_dict(),
            "library": self.library.state_dict(),
            "inference": self.inference.state_dict(),
            "records": list(self.records),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mixture.load_state_dict(state["mixture"])
        self.library.load_state_dict(state["library"])
        self.inference.load_state_dict(state["inference"])
        self.records = list(state["records"])
        # The records file may hold a line of the period the run was interrupted in.
        text = "".join(json.dumps(r) + "\n" for r in self.records)
        (self.run.run_dir / RECORDS_FILE).write_text(text)

    def summary(self) -> dict[str, Any]:
        done = self.run.state.periods_done
        assignments = [a + 1 for a in self.inference.assignments[:done]]
        # L after the last finished period: clusters opened by an unfinished one do not count.
        num_clusters = self.records[done - 1]["num_clusters"] if done else 0
        return {"num_clusters": num_clusters, "assignments": assignments}
