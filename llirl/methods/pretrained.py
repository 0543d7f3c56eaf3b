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

A long pre-training (MAML's meta-training: hours under the paper's locomotion protocol) saves its
progress into the run directory as it goes (:class:`PretrainProgress`), and stops at an iteration's
end when the run is asked to stop, so that an interrupted run continues it (``resume=true``)
rather than starting it over.
"""

from __future__ import annotations

import copy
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
from llirl.errors import DamagedFileError, RunInterrupted
from llirl.methods.base import LifelongMethod, RunContext
from llirl.rundir import PRETRAIN_FILE, atomic_write_bytes
from llirl.seeding import global_rng_state, make_generator, set_global_rng_state
from llirl.storage import encode, read_verified

if TYPE_CHECKING:
    from collections.abc import Iterator

DEFAULT_CACHE_DIR = Path(os.environ.get("LLIRL_CACHE_DIR", Path.home() / ".cache" / "llirl"))
#: Code that shapes the universal policy beyond the classes of the run's pieces: how the trainer
#: and the learner are assembled, and the learners' losses and advantages (built by name).
PRETRAIN_MODULES = frozenset({"llirl.trainer.build", "llirl.objectives"})

log = logging.getLogger(__name__)


class PretrainProgress:
    """A pre-training loop's progress in the run directory, saved at iteration ends.

    What is saved is everything the next iteration reads: the actor's parameters, the optimiser's
    state, the pre-training generator and the global RNGs, with the iteration count and the env
    steps so far. Continuing from it gives, bit for bit, the policy an uninterrupted pre-training
    gives. The file is a verified file tagged with the run's cache key (:meth:`PretrainedRestart.
    cache_key`): a damaged one, or one from other settings or other code, is passed over with a
    warning and the pre-training starts over.

    Args:
        method: the method whose pre-training this is (its run, actor and cache key).
        optimizer: the pre-training's optimiser.
        generator: the pre-training stream.
        interval_s: seconds between saves (``0``: at every iteration); the last iteration, and an
            iteration after which the run was asked to stop, are always saved.
    """

    def __init__(
        self,
        method: PretrainedRestart,
        optimizer: torch.optim.Optimizer,
        generator: torch.Generator,
        interval_s: float,
    ) -> None:
        self.method, self.optimizer, self.generator = method, optimizer, generator
        self.interval_s = float(interval_s)
        self.path = method.run.run_dir / PRETRAIN_FILE
        self.key = method.cache_key()
        self._saved_at = self._started_at = time.monotonic()
        #: wall time of the pre-training in the sessions before this one (continued runs)
        self.earlier_wall_s = 0.0

    def restore(self) -> tuple[int, int]:
        """Loads the saved progress when there is one of this run; returns ``(iterations done,
        env steps)``, ``(0, 0)`` when the pre-training starts from the beginning. A file that
        cannot be applied whole leaves the actor, the optimiser and the generators as they were."""
        if not self.path.is_file():
            return 0, 0
        actor = self.method.run.actor
        before = self._state()
        try:
            state = read_verified(self.path, map_location=actor.log_std.device)
            if state.get("key") != self.key:
                raise DamagedFileError(self.path, "it belongs to other settings or other code")
            self._apply(state)
            done, steps = int(state["iteration"]), int(state["env_steps"])
            self.earlier_wall_s = float(state["wall_time_s"])
        except (DamagedFileError, KeyError, TypeError, AttributeError, RuntimeError) as exc:
            self._apply(before)
            reason = exc.reason if isinstance(exc, DamagedFileError) else f"bad layout ({exc})"
            log.warning("pre-training progress %s is not used: %s; pre-training from the start",
                        self.path, reason)  # fmt: skip
            return 0, 0
        log.info("continuing the pre-training after iteration %d (%s)", done, self.path)
        return done, steps

    def _state(self) -> dict[str, Any]:
        """What the next iteration reads: the actor, the optimiser and the random streams."""
        return {
            "actor": {k: v.clone() for k, v in self.method.run.actor.state_dict().items()},
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "generator": self.generator.get_state(),
            "global_rng": global_rng_state(),
        }

    def _apply(self, state: dict[str, Any]) -> None:
        self.method.run.actor.load_state_dict(state["actor"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        set_global_rng_state(state["global_rng"])

    def iteration_done(self, done: int, total: int, env_steps: int) -> None:
        """Called after each iteration: saves when due, then stops the run if it was asked to.

        Raises:
            RunInterrupted: the run was asked to stop; the progress is saved.
        """
        self.method.run.pretraining_progress(done, total)
        try:
            self.method.run.stop_if_asked()
        except RunInterrupted:
            self.save(done, total, env_steps)
            raise
        if done == total or time.monotonic() - self._saved_at >= self.interval_s:
            self.save(done, total, env_steps)

    def save(self, done: int, total: int, env_steps: int) -> None:
        state = {
            "key": self.key,
            "iteration": done,
            "env_steps": env_steps,
            **self._state(),
            "wall_time_s": self.earlier_wall_s + time.monotonic() - self._started_at,
        }
        atomic_write_bytes(self.path, encode(state))
        self._saved_at = time.monotonic()
        log.info("pre-training: %d of %d iterations done, %d env steps", done, total, env_steps)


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
        self.progress: PretrainProgress | None = None

    # ----------------------------------------------------------------------- subclass API
    def pretrain(self, run: RunContext, generator: torch.Generator) -> int:
        """Trains ``run.actor`` into the universal policy; returns the environment steps used.

        ``generator`` is the pre-training stream; the actor and the schedule already draw
        from it while this runs (see :meth:`pretrain_streams`).
        """
        raise NotImplementedError

    def track_progress(
        self, optimizer: torch.optim.Optimizer, generator: torch.Generator, interval_s: float
    ) -> PretrainProgress:
        """For a :meth:`pretrain` that saves its progress: the :class:`PretrainProgress` of this
        run's pre-training (call its ``restore`` before the first iteration)."""
        self.progress = PretrainProgress(self, optimizer, generator, interval_s)
        return self.progress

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
        earlier = 0.0 if self.progress is None else self.progress.earlier_wall_s
        self.universal = {k: v.detach().clone() for k, v in run.actor.state_dict().items()}
        self.pretrain_info = {
            "pretrain_env_steps": int(steps),
            "pretrain_wall_time_s": round(earlier + time.perf_counter() - start, 3),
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
        if period > 0:  # the first period's checkpoint holds the universal policy
            (run.run_dir / PRETRAIN_FILE).unlink(missing_ok=True)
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
