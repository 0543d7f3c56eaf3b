"""Baselines that pre-train a universal policy, then restart from it at every period.

The paper's protocol for Robust, Adaptive and MAML: a universal policy is trained on tasks drawn
from the task distribution (never on the run's task sequence), then every period starts again
from it and adapts with the same per-period budget as LLIRL ("adaptation at execution time").
:class:`PretrainedRestart` holds that protocol once; a subclass provides :meth:`pretrain`.

Pre-training draws from its own generators (the ``pretrain`` stream of the run's seed), so the
evaluation streams (tasks, actions) are the same whether the universal policy was trained now or
read from the cache. The cache key is a hash of every setting that determines the policy, of the
package's version and of the source of the code that trains it (:func:`~llirl.codehash.
code_digest`), so that changed pre-training code is never served an old policy. A cache file is
a verified file (:mod:`llirl.storage`): a damaged or planted one is pre-trained again and
replaced, never loaded, and nothing in it runs.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from torchrl.envs import EnvBase

from llirl import __version__
from llirl.codehash import code_digest, modules_of
from llirl.errors import DamagedFileError
from llirl.methods.base import LifelongMethod, RunContext
from llirl.rundir import atomic_write_bytes
from llirl.seeding import make_generator
from llirl.storage import encode, read_verified

if TYPE_CHECKING:
    from collections.abc import Iterator

DEFAULT_CACHE_DIR = Path(os.environ.get("LLIRL_CACHE_DIR", Path.home() / ".cache" / "llirl"))
#: Code that shapes the universal policy beyond the classes of the run's pieces: how the trainer
#: and the learner are assembled, and the learners' losses and advantages (built by name).
PRETRAIN_MODULES = frozenset({"llirl.trainer.build", "llirl.objectives"})

log = logging.getLogger(__name__)


class PretrainedRestart(LifelongMethod):
    """Pre-trains (or loads) a universal policy; every period restarts from it.

    Keyword Args:
        pretrain_iterations: policy iterations of pre-training (``m`` episodes each).
        pretrain_cache: read and write the universal policy in the cache. Defaults to ``True``.
        pretrain_cache_dir: the cache folder; ``None`` for ``$LLIRL_CACHE_DIR`` or
            ``~/.cache/llirl``.
    """

    def __init__(
        self,
        *,
        pretrain_iterations: int = 100,
        pretrain_cache: bool = True,
        pretrain_cache_dir: str | None = None,
    ) -> None:
        super().__init__()
        if int(pretrain_iterations) < 1:
            raise ValueError(f"pretrain_iterations must be >= 1, got {pretrain_iterations}")
        self.pretrain_iterations = int(pretrain_iterations)
        self.pretrain_cache = bool(pretrain_cache)
        self.cache_dir = Path(pretrain_cache_dir) if pretrain_cache_dir else DEFAULT_CACHE_DIR
        self.universal: dict[str, torch.Tensor] | None = None
        self.pretrain_info: dict[str, Any] = {}

    # ----------------------------------------------------------------------- subclass API
    def pretrain(self, run: RunContext, generator: torch.Generator) -> int:
        """Trains ``run.actor`` into the universal policy; returns the environment steps used.

        ``generator`` is the pre-training stream; the actor and the schedule already draw
        from it while this runs (see :meth:`pretrain_streams`).
        """
        raise NotImplementedError

    def cache_settings(self) -> dict[str, Any]:
        """Method settings that change the universal policy (beyond the run's own)."""
        return {"pretrain_iterations": self.pretrain_iterations}

    # -------------------------------------------------------------------------- protocol
    def code_modules(self) -> set[str]:
        """The modules whose code makes the universal policy: those of the method's, the run's,
        the actor's, the loss's, the env's and the schedule's classes, and
        :data:`PRETRAIN_MODULES` (with everything of the package they import)."""
        run = self.run
        pieces = (self, run, run.actor, run.loss, run.base_env, run.schedule)
        return modules_of(*pieces) | PRETRAIN_MODULES

    def cache_key(self) -> str:
        """A hash of what determines the universal policy: the settings, the seed, the versions
        of torch and of this package, and the digest of the pre-training code."""
        info = self.run.info
        settings = {
            "method": type(self).__name__,
            "method_settings": self.cache_settings(),
            **info.settings,
            "episodes": info.episodes,
            "seed": info.seed,
            "torch": torch.__version__.split("+")[0],
            "llirl": __version__,
            "code": code_digest(self.code_modules()),
        }
        text = json.dumps(settings, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def cache_path(self) -> Path:
        """This run's file in the cache folder."""
        return self.cache_dir / f"{self.name}-{self.cache_key()}.pt"

    @contextmanager
    def pretrain_streams(self, generator: torch.Generator) -> Iterator[None]:
        """Makes the actor and the schedule draw from ``generator`` for the duration."""
        run = self.run
        actor_gen, schedule_gen = run.actor.generator, run.schedule.generator
        run.actor.generator, run.schedule.generator = generator, generator
        try:
            yield
        finally:
            run.actor.generator, run.schedule.generator = actor_gen, schedule_gen

    def _read_cache(self, path: Path) -> bool:
        """Takes the universal policy from ``path``; ``False`` (with a warning when the file is
        there but damaged or planted) when it has to be pre-trained."""
        if not path.is_file():
            return False
        try:
            cached = read_verified(path, map_location=self.run.actor.log_std.device)
            policy, info = cached["policy"], dict(cached["info"])
            if not all(isinstance(v, torch.Tensor) for v in policy.values()):
                raise DamagedFileError(path, "its policy holds values other than tensors")
        except (DamagedFileError, KeyError, TypeError, AttributeError) as exc:
            reason = exc.reason if isinstance(exc, DamagedFileError) else f"bad layout ({exc})"
            log.warning("cached universal policy %s is not used: %s; pre-training again, and "
                        "replacing it", path, reason)  # fmt: skip
            return False
        self.universal = policy
        self.pretrain_info = {**info, "pretrain_cached": True}
        return True

    def _load_or_train(self) -> None:
        run = self.run
        path = self.cache_path()
        if self.pretrain_cache and self._read_cache(path):
            return
        generator = make_generator(run.info.seed, "pretrain", run.actor.log_std.device)
        start = time.perf_counter()
        with self.pretrain_streams(generator):
            steps = self.pretrain(run, generator)
        self.universal = {k: v.detach().clone() for k, v in run.actor.state_dict().items()}
        self.pretrain_info = {
            "pretrain_env_steps": int(steps),
            "pretrain_wall_time_s": round(time.perf_counter() - start, 3),
        }
        if self.pretrain_cache:
            atomic_write_bytes(path, encode({"policy": self.universal, "info": self.pretrain_info}))
        self.pretrain_info["pretrain_cached"] = False

    def on_period_start(self, period: int) -> None:
        run = self.run
        if self.universal is None:
            self._load_or_train()
            run.state.env_steps += self.pretrain_info["pretrain_env_steps"]
        assert self.universal is not None
        run.actor.load_state_dict(self.universal)
        run.actor.zero_grad(set_to_none=True)  # no gradient of pre-training may leak in
        run.optimizer.state.clear()

    def evaluation_policy(
        self, env: EnvBase, generator: torch.Generator
    ) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """The universal policy, before any adaptation (the current one before pre-training)."""
        if self.universal is None:
            return super().evaluation_policy(env, generator)
        return self.universal, {"policy": "universal"}

    def state_dict(self) -> dict[str, Any]:
        return {"universal": self.universal, "pretrain_info": dict(self.pretrain_info)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.universal = state["universal"]
        self.pretrain_info = dict(state["pretrain_info"])

    def summary(self) -> dict[str, Any]:
        info = self.pretrain_info
        return {
            **super().summary(),
            "pretrain_env_steps": info.get("pretrain_env_steps"),
            "pretrain_wall_time_s": info.get("pretrain_wall_time_s"),
        }
