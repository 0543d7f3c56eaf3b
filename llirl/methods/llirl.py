"""LLIRL: a library of (policy, environment model) pairs clustered online (Algorithm 1).

At each period the agent explores with a uniform policy, infers which environment cluster the
data comes from with the :class:`~llirl.mixture.EnvModelMixture` (CRP prior, online EM, a new
cluster when the data calls for it), starts from that cluster's policy, trains it on the period,
and writes it back. The period-start and period-end steps are the two trainer hooks of
:mod:`llirl.methods.llirl_hooks`; this class builds them from the run's pieces and reports the
clusters.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any, cast

import torch
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.trainers import TrainerHookBase

from llirl.choices import (
    AUTO,
    EXPLORE_MODES,
    ExploreMode,
    LikelihoodMode,
    MixtureKind,
    StartMode,
    check_settings,
)
from llirl.collectors.episodes import EpisodeCollector
from llirl.errors import ConfigError
from llirl.methods.base import LifelongMethod, RunContext
from llirl.methods.env_fit import EnvFit, fit_to_env, for_model, resolve
from llirl.methods.library import PolicyLibrary, as_names, check_entries
from llirl.methods.llirl_hooks import ClusterInferenceHook, NewPolicyInit, PolicyWriteBackHook
from llirl.methods.start_rule import PolicyComparison, StartRule
from llirl.mixture.conjugate import EnvModelMixture
from llirl.mixture.mixture import InferenceResult, MixtureBase
from llirl.mixture.mlp import MLPEnvMixture
from llirl.mixture.windows import check_model, exploration_windows, input_dim, output_dim
from llirl.periods import metrics as names
from llirl.policies.exploration import ExplorationPolicy
from llirl.policies.gaussian import UniformPolicy
from llirl.rundir import CLUSTERS_FILE, strict_json
from llirl.seeding import make_generator
from llirl.storage import from_json_tensor, json_tensor

#: The mixture families by name (``LLIRL(mixture=...)``); the config builds its own from the
#: ``method/mixture`` group (``conf/method/mixture/<name>.yaml``).
MIXTURE_FAMILIES: dict[str, Callable[..., MixtureBase]] = {
    "conjugate": functools.partial(
        cast(Callable[..., MixtureBase], EnvModelMixture), noise_dof=AUTO, prior_precision=AUTO
    ),
    "mlp": MLPEnvMixture,
}
#: A family: a mixture class, or a partial of one holding its own settings.
MixtureFactory = Callable[..., MixtureBase]


def _family(mixture: str | MixtureFactory) -> MixtureFactory:
    """The factory of ``mixture``: a family's name or a callable building the mixture."""
    if isinstance(mixture, str):
        check_settings(mixture=mixture)
        return MIXTURE_FAMILIES[mixture]
    if not callable(mixture):
        raise TypeError(f"mixture must be a family name or a callable, got {mixture!r}")
    return mixture


class LLIRL(LifelongMethod):
    """Lifelong incremental RL with online Bayesian inference.

    The settings' defaults live in the method's config (``conf/method/llirl.yaml``, typed by
    its schema), where each is described; this class takes them as they come.

    Keyword Args:
        mixture: the environment models' family: ``"conjugate"`` (Bayesian linear regression on
            random features, exact online posterior; :class:`~llirl.mixture.EnvModelMixture`),
            ``"mlp"`` (the paper's MLPs trained by EM; :class:`~llirl.mixture.MLPEnvMixture`),
            each with its own defaults, or a callable ``(in_dim, out_dim, *, zeta, likelihood,
            temperature, hard_counts, normalise, generator, device) -> MixtureBase``, such as
            ``functools.partial(EnvModelMixture, num_features=128)``: what the
            ``method/mixture`` group builds from its family's keys. A partial's keywords
            ``noise_dof="auto"`` and ``prior_precision="auto"`` (the ``"conjugate"`` family's,
            and the config's defaults) are decided from the env
            (:func:`~llirl.methods.env_fit.fit_to_env`).
        zeta, likelihood, temperature, hard_counts, normalise: the settings every family shares
            (see :class:`~llirl.mixture.MixtureBase`).
        window: ``h``, consecutive steps per environment-model sample.
        model: environment-model form (``g1``/``g2``/``g3``/``gr``); ``"auto"``: from what the
            env's tasks change (:func:`~llirl.methods.env_fit.fit_to_env`, as the other
            ``"auto"`` settings).
        state_change: ``g2`` and ``g3`` predict the change of state ``s' - s``; ``False``: the
            next state (the paper).
        explore_episodes: exploration batches (of ``m`` episodes) per period; ``"auto"``: 3
            on an env that publishes its reward's input, else 1.
        explore: the behaviour policy of the exploration: ``"uniform"`` (the paper), ``"env"``
            (the environment's own explorer, its ``exploration_policy(generator)``),
            ``"policy"`` (the policy trained last), ``"mixed"`` (half the episodes each) or
            ``"frozen"`` (see :class:`ExplorationPolicy`); ``"auto"``: ``"env"`` where the
            tasks differ in a few places of the dynamics alone, else ``"uniform"``.
        new_policy_init: ``"from_best"``, ``"from_last"`` or ``"random"``.
        start: ``"cluster"`` (the paper: every period starts from the chosen cluster's policy)
            or ``"compare"`` (one batch with it and one with the policy trained last; the period
            starts from the better; see :class:`PolicyComparison`).
        start_margin: with ``start="compare"``, a candidate replaces the running policy when
            its mean return is higher by more than this many standard errors of the paired
            difference (see :class:`~llirl.methods.start_rule.StartRule`).
        start_cluster_margin: the margin the cluster's own policy must clear against the
            policy kept (the last one or the graft); ``None``: ``start_margin``.
        keep_optimizer_state: keep the learner's optimiser state per cluster.
        shared: entries of the actor's ``state_dict`` (names or module prefixes) that every
            cluster shares instead of keeping its own (see :class:`PolicyLibrary`): ``[]`` (the
            paper) keeps whole policies apart; ``["log_std"]`` shares the exploration noise;
            ``["trunk", "log_std"]`` a trunk under per-cluster output layers (``"trunk"``: the
            actor's ``trunk()`` list, every layer of the mean network but the last).
        graft: with ``start="compare"``, entries (as ``shared``) of a third start candidate:
            the cluster's policy with them taken from the policy trained last; the default
            ``("trunk", "log_std")`` is the cluster's output layer on the last trunk; ``[]``
            leaves two candidates (the cluster's policy and the last one). Unused with
            ``start="cluster"``.
    """

    name = "llirl"

    def __init__(
        self,
        *,
        mixture: MixtureKind | MixtureFactory = "conjugate",
        zeta: float = 1e-9,
        likelihood: LikelihoodMode = "ess",
        temperature: float = 1.0,
        hard_counts: bool = False,
        normalise: bool = True,
        window: int = 1,
        model: str = AUTO,
        state_change: bool = True,
        explore_episodes: int | str = AUTO,
        explore: ExploreMode | str = AUTO,
        new_policy_init: NewPolicyInit = "from_best",
        start: StartMode = "compare",
        start_margin: float = 1.0,
        start_cluster_margin: float | None = None,
        keep_optimizer_state: bool = True,
        shared: Sequence[str] = (),
        graft: Sequence[str] = ("trunk", "log_std"),
    ) -> None:
        super().__init__()
        check_settings(
            model=model, zeta=zeta, likelihood=likelihood, temperature=temperature, start=start,
            explore=explore, window=window, new_policy_init=new_policy_init,
            explore_episodes=explore_episodes,
        )  # fmt: skip
        self.family = _family(mixture)
        self.mixture_settings: dict[str, Any] = {
            "zeta": zeta,
            "likelihood": likelihood,
            "temperature": temperature,
            "hard_counts": bool(hard_counts),
            "normalise": bool(normalise),
        }
        self.window = int(window)
        #: the settings as given (``"auto"`` kept): :meth:`setup` resolves them for its env
        self.requested: dict[str, Any] = {
            "model": model, "explore_episodes": explore_episodes, "explore": explore,
        }  # fmt: skip
        self.state_change = bool(state_change)
        self.new_policy_init = new_policy_init
        self.start = start
        self.start_rule = StartRule(
            margin=float(start_margin),
            cluster_margin=None if start_cluster_margin is None else float(start_cluster_margin),
        )
        self.keep_optimizer_state = bool(keep_optimizer_state)
        self.shared, self.graft = as_names(shared, "shared"), as_names(graft, "graft")
        self.records: list[dict[str, Any]] = []
        #: each record as stored in the checkpoints (:func:`~llirl.storage.json_tensor`), made
        #: once: a record does not change after its period
        self._stored_records: list[torch.Tensor] = []
        #: :meth:`resolved` as of the last finished period (the summary's ``resolved``): a
        #: summary written in the middle of a period describes the checkpoint, not the
        #: mixture that period is changing
        self._resolved: dict[str, Any] = {}

    def setup(self, run: RunContext) -> None:
        super().setup(run)
        env = run.base_env
        fit = fit_to_env(env)
        self.kind, self.explore, self.explore_episodes = self.env_settings(fit)
        try:
            width = input_dim(self.kind, env.obs_dim, env.act_dim,
                              getattr(env, "reward_input_dim", 0))  # fmt: skip
        except ValueError as exc:
            raise ConfigError("method.model", str(exc)) from exc
        dims = (self.window * width, self.window * output_dim(self.kind, env.obs_dim))
        self.mixture = self.build_mixture(dims, fit, self.kind, env.device, run.info.seed)
        self.library = PolicyLibrary(
            keep_optimizer_state=self.keep_optimizer_state,
            shared=actor_entries("shared", self.shared, run.actor),
        )
        uniform = UniformPolicy(
            env.action_low, env.action_high, env.act_dim, generator=run.generators["explore"]
        )
        own = None
        if self.explore == "env":
            own = env_explorer(env, run.generators["explore"], "method.explore")
        behaviour = ExplorationPolicy(
            uniform, run.actor, mode=self.explore, generator=run.generators["explore"], own=own
        )
        explorer = EpisodeCollector(run.env, behaviour)
        self.inference = ClusterInferenceHook(
            self.mixture,
            self.library,
            run.actor,
            explorer,
            model=self.kind,
            window=self.window,
            explore_batches=self.explore_episodes,
            new_policy_init=self.new_policy_init,
            action_bounds=(float(env.action_low), float(env.action_high)),
            state_change=self.state_change,
            comparison=self._comparison(run),
            graft=actor_entries("graft", self.graft, run.actor),
            start_rule=self.start_rule,
            optimizer=run.optimizer,
            state=run.state,
            generator=make_generator(run.info.seed, "library", env.device),
            on_result=self._record,
        )
        self.write_back = PolicyWriteBackHook(self.library, run.actor, run.optimizer)
        self._resolved = self.resolved()

    def on_period_end(self, period: int) -> None:
        self._resolved = self.resolved()

    def _comparison(self, run: RunContext) -> PolicyComparison | None:
        """The start comparison (``start="compare"``): one batch per candidate on the run's
        env, on common random numbers; ``None`` for ``start="cluster"``."""
        if self.start == "cluster":
            return None
        return PolicyComparison(
            run.env,
            run.actor,
            generator=make_generator(run.info.seed, "compare", run.base_env.device),
            make_env=lambda rows: run.make_env(rows, torch.Generator()),
        )

    def env_settings(self, fit: EnvFit) -> tuple[str, ExploreMode, int]:
        """``(model, explore, explore_episodes)`` on an env of ``fit``: the values given, each
        ``"auto"`` replaced by the fit's."""
        kind = check_model(resolve(self.requested["model"], fit.model), "method.model")
        explore = cast(ExploreMode, resolve(self.requested["explore"], fit.explore))
        return kind, explore, int(resolve(self.requested["explore_episodes"], fit.explore_episodes))

    def build_mixture(
        self, dims: tuple[int, int], fit: EnvFit, kind: str, device: Any, seed: int
    ) -> MixtureBase:
        """The family's mixture of ``dims = (in, out)`` for a model of ``kind``, its ``"auto"``
        settings (a partial's ``noise_dof``, ``prior_precision``, ``target_spread``) taken from
        ``fit``; the env's spread of the rewards only where every output ``kind`` predicts is a
        reward."""
        family, fit = self.family, for_model(fit, kind)
        if isinstance(family, functools.partial):  # its "auto" keywords: the fit's values
            given = {k: getattr(fit, k) if v == AUTO else v for k, v in family.keywords.items()}
            family = functools.partial(family.func, *family.args, **given)
        models = make_generator(seed, "models")
        return family(*dims, generator=models, device=device, **self.mixture_settings)

    def hooks(self) -> list[TrainerHookBase]:
        return [self.inference, self.write_back]

    def evaluation_policy(
        self, env: EnvBase, generator: torch.Generator
    ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """The period-start inference without its side effects: uniform exploration of ``env``
        (its noise from ``generator``), the most probable existing cluster by
        :meth:`~llirl.mixture.MixtureBase.score` (which changes nothing), and that
        cluster's policy. Before the first cluster: the current policy."""
        if not len(self.library):
            return super().evaluation_policy(env, generator)
        base = env.base_env if isinstance(env, TransformedEnv) else env
        bounds = (float(base.action_low), float(base.action_high))
        behaviour: Any = UniformPolicy(*bounds, base.act_dim, generator=generator)
        if self.explore == "env":  # the env's own explorer, on the evaluation's stream
            behaviour = env_explorer(base, generator, "method.explore")
        snapshot = getattr(self.inference.behaviour, "snapshot", None)
        if snapshot is not None:  # a frozen explorer judges every task with its own behaviour
            behaviour = ExplorationPolicy(behaviour, snapshot, mode="policy", generator=generator)
        explorer = EpisodeCollector(env, behaviour)
        x, y, episodes, _ = exploration_windows(
            explorer.rollout,
            self.explore_episodes,
            self.kind,
            self.window,
            action_bounds=bounds,
            state_change=self.state_change,
        )
        cluster = self.mixture.score(x, y, episodes).cluster
        return self.library.policy(cluster, self.run.actor), {"cluster": cluster + 1}

    def _record(self, period: int, result: InferenceResult, record: dict[str, Any]) -> None:
        run = self.run
        self.records.append(record)
        self._stored_records.append(json_tensor(record))
        with open(run.run_dir / CLUSTERS_FILE, "a") as f:
            f.write(strict_json(record) + "\n")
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
            # the live tensors (the checkpoint only reads them): no copy of the Gram matrices
            "mixture": self.mixture.state_dict(keep_vars=True),
            "library": self.library.state_dict(),
            "records": list(self._stored_records),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mixture.load_state_dict(state["mixture"])
        self.library.load_state_dict(state["library"])
        # a checkpoint of the previous format holds the records themselves
        stored = state["records"]
        self.records = [r if isinstance(r, dict) else from_json_tensor(r) for r in stored]
        self._stored_records = [json_tensor(r) if isinstance(r, dict) else r for r in stored]
        self._resolved = self.resolved()
        # The records file may hold a line of the period the run was interrupted in.
        text = "".join(strict_json(r) + "\n" for r in self.records)
        (self.run.run_dir / CLUSTERS_FILE).write_text(text)

    def summary(self) -> dict[str, Any]:
        done = self.run.state.periods_done
        assignments = [a + 1 for a in self.inference.assignments[:done]]
        # L after the last finished period: clusters opened by an unfinished one do not count.
        num_clusters = self.records[done - 1]["num_clusters"] if done else 0
        return {
            "num_clusters": num_clusters,
            "assignments": assignments,
            "resolved": dict(self._resolved),
        }

    def period_note(self, period: int) -> str:
        """The period's cluster (and whether it opened it), the library's size and the policy
        the period started from (``clusters.jsonl``'s ``start``)."""
        if period >= len(self.records):
            return ""
        record = self.records[period]
        return (
            f"cluster {record['cluster']} of {record['num_clusters']}"
            f"{' (new)' if record['expanded'] else ''}, started from {record['start']}"
        )

    def resolved(self) -> dict[str, Any]:
        """The settings the run judges its periods with, every ``auto`` replaced by what it
        became on this env (:func:`~llirl.methods.env_fit.fit_to_env`) and the mixture's
        choices from the data (:meth:`~llirl.mixture.MixtureBase.settings`), as the mixture
        stands now; the summary's ``resolved`` is this as of the last finished period, so that
        a run's files say what ``auto`` meant."""
        return {
            "model": self.kind,
            "explore": self.explore,
            "explore_episodes": self.explore_episodes,
            **self.mixture.settings(),
        }


def env_explorer(env: Any, generator: torch.Generator, key: str) -> Any:
    """The environment's own explorer (``explore="env"``): ``env.exploration_policy(generator)``,
    refused with the setting named when the environment has none."""
    factory = getattr(env, "exploration_policy", None)
    if not callable(factory):
        raise ConfigError(
            key,
            f"'env' needs an environment with an exploration_policy(generator) method; "
            f"{type(env).__name__} has none (use one of "
            f"{', '.join(m for m in EXPLORE_MODES if m != 'env')})",
        )
    return factory(generator)


def actor_entries(setting: str, names: list[str], actor: torch.nn.Module) -> list[str]:
    """The actor entries ``method.<setting>`` names, the alias ``"trunk"`` replaced by the
    actor's own list (``trunk()``: every layer but the output layer, for
    :class:`~llirl.policies.GaussianMLPActor`); names that match nothing are refused."""
    entries: list[str] = []
    for name in names:
        trunk = getattr(actor, "trunk", None)
        if name == "trunk" and not callable(trunk):
            raise ConfigError(
                f"method.{setting}",
                f"'trunk' needs an actor with a trunk() method, {type(actor).__name__} has "
                f"none; name its entries instead: {list(actor.state_dict())}",
            )
        entries.extend(trunk() if name == "trunk" and callable(trunk) else [name])
    try:
        check_entries(entries, actor, setting)
    except ValueError as exc:  # named as the setting is typed
        message = str(exc).removeprefix(f"{setting}: ")
        trunk = getattr(actor, "trunk", None)
        if callable(trunk):
            message += f", or 'trunk' (this actor's {list(trunk())})"
        raise ConfigError(f"method.{setting}", message) from exc
    return entries
