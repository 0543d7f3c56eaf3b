"""Checks on a composed run configuration, done before any work starts.

The command line's own checks (group options, keys that moved, one-line errors) are
:mod:`llirl.commandline`'s; a resumed run's comparison with its saved settings is
:func:`llirl.rundir.differing_settings`. The checks here cover the values inside the groups.
Each failure raises :class:`~llirl.errors.ConfigError` naming the setting as it is typed on the
command line and the allowed range.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from omegaconf import DictConfig, OmegaConf

from llirl.choices import AUTO, CHOICES, RANGES, SCHEDULE_KINDS, SCHEDULE_ORDERS
from llirl.errors import ConfigError

#: The paper's number of periods, used when neither ``schedule.num_periods`` nor a tasks file
#: says otherwise.
DEFAULT_NUM_PERIODS = 50

_MISSING = object()


def _get(cfg: DictConfig, key: str, default: Any = _MISSING) -> Any:
    value = OmegaConf.select(cfg, key, default=_MISSING)
    if value is _MISSING:
        if default is _MISSING:
            raise ConfigError(key, "missing from the configuration")
        return default
    return value


def _number(cfg: DictConfig, key: str, *, integer: bool = False, infinite: bool = False) -> float:
    value = _get(cfg, key)
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(key, f"must be {kind}, got {value!r}")
    if integer and not isinstance(value, int):
        raise ConfigError(key, f"must be {kind}, got {value!r}")
    if not (infinite and math.isinf(float(value))) and not math.isfinite(float(value)):
        raise ConfigError(key, f"must be finite, got {value!r}")
    return value


def check_range(
    cfg: DictConfig,
    key: str,
    test: Callable[[float], bool],
    allowed: str,
    *,
    integer: bool = False,
    optional: bool = False,
    infinite: bool = False,
) -> None:
    """Raises :class:`ConfigError` unless ``cfg[key]`` is a number for which ``test`` holds
    (``None`` passes if ``optional``, ``+-inf`` reaches ``test`` only if ``infinite``)."""
    if optional and _get(cfg, key, None) is None:
        return
    value = _number(cfg, key, integer=integer, infinite=infinite)
    if not test(value):
        raise ConfigError(key, f"must be {allowed}, got {value!r}")


def validate_run_config(cfg: DictConfig) -> None:
    """Checks every setting the lifelong loop reads; raises on the first bad one."""
    check_range(cfg, "seed", lambda v: v >= 0, ">= 0", integer=True)
    if _get(cfg, "resume", False) and _get(cfg, "overwrite", False):
        raise ConfigError(
            "overwrite",
            "true with resume=true: continue the run (resume) or start it over "
            "(overwrite), not both",
        )
    check_range(
        cfg, "schedule.num_periods", lambda v: v >= 1, ">= 1 (or null)", integer=True, optional=True
    )
    check_range(cfg, "train.iterations", lambda v: v >= 1, ">= 1", integer=True)
    check_range(cfg, "train.episodes", lambda v: v >= 1, ">= 1", integer=True)
    check_range(cfg, "env.horizon", lambda v: v >= 1, ">= 1", integer=True)
    check_range(cfg, "learner.gamma", lambda v: 0 < v <= 1, "in (0, 1]")
    check_range(cfg, "learner.optimizer.lr", lambda v: v > 0, "> 0")
    check_range(
        cfg,
        "learner.max_grad_norm",
        lambda v: v > 0,
        "> 0 (or null for no clipping)",
        optional=True,
    )
    _validate_learner(cfg)
    _validate_env(cfg)
    check_range(cfg, "policy.init_std", lambda v: v > 0, "> 0")
    hidden = _get(cfg, "policy.hidden")
    if not OmegaConf.is_list(hidden) or not all(
        isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden
    ):
        raise ConfigError("policy.hidden", f"must be a list of integers >= 1, got {hidden!r}")
    check_range(
        cfg,
        "threads",
        lambda v: v >= 1,
        ">= 1 (or null for torch's default)",
        integer=True,
        optional=True,
    )
    _validate_method(cfg)
    _validate_schedule(cfg)
    check_range(cfg, "eval.every", lambda v: v >= 0, ">= 0 (0: off)", integer=True, optional=True)
    check_range(cfg, "eval.probe", lambda v: v >= 0, ">= 0", integer=True, optional=True)
    check_range(cfg, "eval.tasks", lambda v: v >= 1, ">= 1 (or null: all)", integer=True,
                optional=True)  # fmt: skip
    check_range(cfg, "eval.episodes", lambda v: v >= 1, ">= 1 (or null)", integer=True,
                optional=True)  # fmt: skip
    check_range(cfg, "checkpoint.keep", lambda v: v >= 1, ">= 1 (the newest checkpoint and the "
                "keep - 1 before it)", integer=True, optional=True)  # fmt: skip
    _validate_device(cfg)  # last: the one check that imports torch (seconds); the rest are instant


def _validate_schedule(cfg: DictConfig) -> None:
    tasks_file = _get(cfg, "schedule.tasks_file", None)
    if tasks_file is not None and not isinstance(tasks_file, str):
        raise ConfigError("schedule.tasks_file", f"must be a path or null, got {tasks_file!r}")
    schedule = _get(cfg, "schedule")
    if "kind" in schedule:
        _check_choice(cfg, "schedule.kind", SCHEDULE_KINDS)
    if "order" in schedule:
        _check_choice(cfg, "schedule.order", SCHEDULE_ORDERS)
    for key, test, allowed, integer in (
        ("num_tasks", lambda v: v >= 1, ">= 1", True),
        ("block", lambda v: v >= 1, ">= 1", True),
        ("jitter", lambda v: v >= 0 and math.isfinite(v), "finite and >= 0", False),
        ("step", lambda v: v >= 0 and math.isfinite(v), "finite and >= 0", False),
    ):
        if key in schedule:
            check_range(cfg, f"schedule.{key}", test, allowed, integer=integer)


def _validate_learner(cfg: DictConfig) -> None:
    """The PPO learner's settings (the keys a learner config has)."""
    learner = _get(cfg, "learner")
    if "epochs" in learner:
        check_range(cfg, "learner.epochs", lambda v: v >= 1, ">= 1", integer=True)
    if "clip_epsilon" in _get(cfg, "learner.loss"):
        check_range(cfg, "learner.loss.clip_epsilon", lambda v: 0 < v < 1, "in (0, 1)")
    if "entropy_coeff" in _get(cfg, "learner.loss"):
        check_range(cfg, "learner.loss.entropy_coeff", lambda v: v >= 0, ">= 0")
    if _get(cfg, "learner.advantage", None) is not None:
        check_range(cfg, "learner.advantage.gamma", lambda v: 0 < v <= 1, "in (0, 1]")
        check_range(cfg, "learner.advantage.lmbda", lambda v: 0 <= v <= 1, "in [0, 1]")
        check_range(cfg, "learner.advantage.reg_coeff", lambda v: v >= 0, ">= 0")


def _validate_env(cfg: DictConfig) -> None:
    """The environment settings beyond the horizon (the keys an env config has)."""
    if _get(cfg, "env.velocity_range", None) is not None:
        rng = _get(cfg, "env.velocity_range")
        ok = OmegaConf.is_list(rng) and len(rng) == 2
        values = list(rng) if ok else []
        if (
            not ok
            or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in values
            )
            or not values[1] > values[0]
        ):
            raise ConfigError(
                "env.velocity_range", f"must be [low, high] with finite low < high, got {rng!r}"
            )


def _validate_device(cfg: DictConfig) -> None:
    import torch

    value = _get(cfg, "device")
    try:
        device = torch.device(value)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(
            "device", f"not a torch device: {value!r} (e.g. cpu, cuda, cuda:0)"
        ) from exc
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device", f"{value!r} asked for, but CUDA is not available here; use cpu")


def _check_choice(cfg: DictConfig, key: str, allowed: tuple[Any, ...]) -> None:
    value = _get(cfg, key)
    if value not in allowed:
        names = ", ".join("null" if a is None else str(a) for a in allowed)
        raise ConfigError(key, f"must be one of {names}; got {value!r}")


def _validate_method(cfg: DictConfig) -> None:
    """Range checks of the method settings, applied to the keys a method's config has."""
    method = _get(cfg, "method")
    _check_settings(cfg, "method", [str(k) for k in method if k != "mixture"])
    for key in ("shared", "graft"):
        if key not in method:
            continue
        names = _get(cfg, f"method.{key}")
        if not OmegaConf.is_list(names) or not all(isinstance(n, str) and n for n in names):
            raise ConfigError(f"method.{key}", f"must be a list of parameter names, got {names!r}")
    if "mixture" in method:
        _validate_mixture(cfg)


def _check_settings(cfg: DictConfig, prefix: str, names: list[str]) -> None:
    """The range and choice checks of :data:`RANGES` / :data:`CHOICES` on ``prefix.<name>``."""
    for name in names:
        key = f"{prefix}.{name}"
        if name in RANGES:
            limits = RANGES[name]
            value = _get(cfg, key, None)
            if limits.automatic and value == AUTO:
                continue
            if limits.automatic and isinstance(value, str):
                raise ConfigError(key, f"must be {limits.text}, got {value!r}")
            check_range(cfg, key, limits.test, limits.text, integer=limits.integer,
                        optional=limits.nullable, infinite=limits.infinite)  # fmt: skip
        if name in CHOICES:
            _check_choice(cfg, key, CHOICES[name])


def _validate_mixture(cfg: DictConfig) -> None:
    """``method.mixture``: a family's node of the ``method/mixture`` group, its values in range."""
    node = _get(cfg, "method.mixture")
    if not isinstance(node, DictConfig):
        raise ConfigError(
            "method.mixture",
            f"is a config group: choose the family with method/mixture={node} (conjugate | mlp)",
        )
    _check_settings(cfg, "method.mixture", [str(k) for k in node if k != "hidden"])
    if "hidden" in node:
        hidden = _get(cfg, "method.mixture.hidden")
        if not OmegaConf.is_list(hidden) or not all(
            isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden
        ):
            raise ConfigError(
                "method.mixture.hidden", f"must be a list of integers >= 1, got {hidden!r}"
            )


def resolve_num_periods(cfg: DictConfig, file_rows: int | None) -> int:
    """The number of periods ``T``: the setting, else the tasks file's rows, else 50.

    Raises:
        ConfigError: ``schedule.num_periods`` asks for more periods than the tasks file holds.
    """
    requested = _get(cfg, "schedule.num_periods", None)
    if file_rows is None:
        return int(requested) if requested is not None else DEFAULT_NUM_PERIODS
    if requested is None:
        return int(file_rows)
    if int(requested) > file_rows:
        raise ConfigError(
            "schedule.num_periods",
            f"asks for {requested} periods but schedule.tasks_file holds {file_rows} tasks; "
            f"allowed: 1..{file_rows}",
        )
    return int(requested)
