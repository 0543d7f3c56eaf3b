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

from llirl.collectors.episodes import EpisodeCollector
from llirl.methods.base import LifelongMethod
from llirl.methods.library import PolicyLibrary
from llirl.methods.llirl_hooks import ClusterInferenceHook, NewPolicyInit, PolicyWriteBackHook
from llirl.mixture.mixture import CandidateInit, EnvModelMixture, InferenceResult, LikelihoodMode
from llirl.mixture.models import MODEL_KINDS, output_dim
from llirl.policies.gaussian import UniformPolicy
from llirl.seeding import make_generator
from llirl.trainer import metrics as names

if TYPE_CHECKING:
    from llirl.trainer.lifelong import LifelongRun

RECORDS_FILE = "clusters.jsonl"


class LLIRL(LifelongMethod):
    """Lifelong incremental RL with online Bayesian inference.

    Keyword Args:
        zeta: CRP concentration. Defaults to ``1.0``.
        window: ``h``, consecutive steps per environment-model sample. Defaults to ``4``.
        sigma: the Gaussian likelihood's constant standard deviation. Defaults to ``0.25``.
        likelihood: ``"sum"`` (eq. 11) or ``"mean"`` (times ``temperature``). Defaults to
            ``"sum"``.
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
        new_policy_init: ``"from_best"``, ``"from_last"`` or ``"random"``.
        keep_optimizer_state: keep the learner's optimiser state per cluster.
    """

    name = "llirl"

    def __init__(
        self,
        *,
        zeta: float = 1.0,
        window: int = 4,
        sigma: float = 0.25,
        likelihood: LikelihoodMode = "sum",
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
        new_policy_init: NewPolicyInit = "from_best",
        keep_optimizer_state: bool = True,
    ) -> None:
        super().__init__()
        if model is not None and model not in MODEL_KINDS:
            raise ValueError(f"model must be one of {MODEL_KINDS} or null, got {model!r}")
        self.mixture_kwargs: dict[str, Any] = {
            "zeta": float(zeta),
            "sigma": float(sigma),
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
        self.window = int(window)
        self.model = model
        self.explore_episodes = None if explore_episodes is None else int(explore_episodes)
        self.new_policy_init = new_policy_init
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
        self.mixture = EnvModelMixture(
            self.window * (env.obs_dim + env.act_dim),
            self.window * output_dim(kind, env.obs_dim),
            generator=make_generator(seed, "models"),
            device=env.device,
            **self.mixture_kwargs,
        )
        self.library = PolicyLibrary(keep_optimizer_state=self.keep_optimizer_state)
        explorer = EpisodeCollector(
            run.env,
            UniformPolicy(
                env.action_low, env.action_high, env.act_dim, generator=run.generators["explore"]
            ),
        )
        self.inference = ClusterInferenceHook(
            self.mixture,
            self.library,
            run.actor,
            explorer,
            model=kind,
            window=self.window,
            explore_batches=self.explore_episodes,
            new_policy_init=self.new_policy_init,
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
