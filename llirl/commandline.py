"""The command line's checks before Hydra runs anything, and its one error style.

Hydra composes the configuration after it has made the run directory, and reports its own errors
in several lines ending in the ``HYDRA_FULL_ERROR`` hint, with exit status 1. The entry points
call :func:`precheck` first: it composes every job's configuration the command line asks for (a
sweep: each swept value once), so that a value of the wrong type, an unknown key, a key added
with ``+`` that no schema knows, and a value out of range are all refused in one line naming the
setting, with exit status 2, before any directory exists.
"""

from __future__ import annotations

import dataclasses
import difflib
import logging
import re
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from tqdm.auto import tqdm

from llirl.errors import ConfigError
from llirl.rundir import MOVED_SETTINGS
from llirl.schema import MIXTURE_SCHEMAS

#: Override keys left to Hydra (its own settings and launchers).
_HYDRA_PREFIXES = ("hydra.", "hydra/")
#: YAML's spelling of the infinities, which Hydra's override grammar does not read.
_YAML_INF = re.compile(r"^([+-]?)\.inf$", re.IGNORECASE)
_TYPE_NAMES = {"Integer": "an integer", "Float": "a number", "Boolean": "true or false"}


def normalize_overrides(overrides: Sequence[str]) -> list[str]:
    """The overrides with YAML's ``.inf`` / ``-.inf`` written as Hydra reads them (``inf``), so
    that a value copied from a YAML file works on the command line too."""
    out = []
    for item in overrides:
        key, sep, value = item.partition("=")
        match = _YAML_INF.match(value) if sep and not key.startswith("-") else None
        out.append(f"{key}={match.group(1)}inf" if match else item)
    return out


def precheck(overrides: Sequence[str], conf_dir: str | Path, config_name: str) -> list[DictConfig]:
    """Composes each configuration the overrides ask for and checks what Hydra lets through.

    A sweep (``seed=0,1,2 method=ca,llirl``) is composed once with every swept key at its first
    value and once more for each further value of each key, which checks every value without
    composing the whole grid.

    Returns:
        The composed configurations (without Hydra's node), the first one with the first values.

    Raises:
        ConfigError: an override cannot be parsed, names no setting, has a value of the wrong
            type, or adds (``+key=``) a key that no schema of the chosen groups has.
    """
    mine = [o for o in overrides if not o.lstrip("+~").startswith(_HYDRA_PREFIXES)]
    parser, parsed = OverridesParser.create(), []
    for item in mine:
        try:
            parsed += parser.parse_overrides([item])
        except HydraException as exc:
            key = item.partition("=")[0].lstrip("+~") or item
            raise ConfigError(key, f"cannot be read in {item!r}: {_first_line(exc)}") from None
    configs = []
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(Path(conf_dir).resolve()), version_base="1.3"):
        swept = [o for o in parsed if o.is_sweep_override()]
        for variant in _variants(parsed):
            try:
                cfg = _compose(config_name, variant)
            except ConfigError as exc:
                raise _in_sweep(exc, variant, swept, config_name) from None
            check_added_keys(cfg, [o for o in parsed if o.is_add() or o.is_force_add()], conf_dir)
            configs.append(cfg)
    GlobalHydra.instance().clear()
    return configs


def _variants(parsed: list[Override]) -> Iterator[list[str]]:
    """Override lists that between them use every swept value once."""
    values = [
        [f"{o.get_key_element()}={v}" for v in o.sweep_string_iterator()]
        if o.is_sweep_override()
        else [o.input_line or ""]
        for o in parsed
    ]
    first = [v[0] for v in values]
    yield first
    for i, options in enumerate(values):
        for option in options[1:]:
            yield [*first[:i], option, *first[i + 1 :]]


def _in_sweep(
    exc: ConfigError, variant: list[str], swept: list[Override], config_name: str
) -> ConfigError:
    """``exc`` with the config choice of the run it arose in (``method=ca``) and one that has the
    setting, where a sweep over a group's options meets a setting some of them lack; ``exc``
    itself where no option has it (a typo) or no group is swept."""
    for override in swept:
        group = override.get_key_element()
        if group not in CHOICE_GROUPS:
            continue
        at = next((i for i, item in enumerate(variant) if item.startswith(f"{group}=")), None)
        if at is None:
            continue
        for option in override.sweep_string_iterator():
            other = [*variant[:at], f"{group}={option}", *variant[at + 1 :]]
            if other == variant:
                continue
            try:
                compose(config_name, overrides=other)
            except (HydraException, OmegaConfBaseException):
                continue
            reason = str(exc).removeprefix(f"{exc.key}: ")
            return ConfigError(
                exc.key,
                f"{reason} with {variant[at]} ({group}={option} has it): a sweep runs every "
                "combination, so sweep a setting of some options in a command of their own",
            )
    return exc


def _compose(config_name: str, overrides: list[str]) -> DictConfig:
    try:
        return compose(config_name, overrides=overrides)
    except (HydraException, OmegaConfBaseException) as exc:
        error = _as_config_error(exc)
        # a missing node (``method.mixture`` under CA) is named by the key typed below it
        typed = [o.partition("=")[0].lstrip("+~") for o in overrides]
        below = [key for key in typed if key.startswith(f"{error.key}.")]
        if len(below) == 1 and str(error).endswith("no such setting"):
            error = ConfigError(below[0], "no such setting")
        raise error from None


def _as_config_error(exc: Exception) -> ConfigError:
    """Hydra's composition error as one line: the setting, what it expected, what it got."""
    cause = exc.__cause__ if isinstance(exc.__cause__, OmegaConfBaseException) else exc
    key = getattr(cause, "full_key", None)
    text = _first_line(cause)
    converted = re.match(r"Value '(.*)' of type '\w+' could not be converted to (\w+)", text)
    if key and converted:
        value, target = converted.groups()
        return ConfigError(key, f"expected {_TYPE_NAMES.get(target, target)}, got {value!r}")
    boolean = re.match(r"Value '(.*)' is not a valid bool", text)
    if key and boolean:
        return ConfigError(key, f"expected true or false, got {boolean.group(1)!r}")
    missing = re.match(r"Key '(.+)' (?:is )?not in (?:'\w+'|struct)", text)
    if key and missing:
        return ConfigError(key, "no such setting" + _did_you_mean(key, exc))
    return ConfigError(key or "command line", text)


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _did_you_mean(key: str, exc: Exception) -> str:
    """The near known keys, read from the schema of the node the key would land in."""
    parent, _, name = key.rpartition(".")
    node = getattr(exc.__cause__, "parent_node", None) or getattr(
        exc.__cause__, "object_type", None
    )
    fields = _schema_fields(node) if node is not None else []
    if not fields and isinstance(node, DictConfig):  # an untyped node: the keys it has
        fields = [str(k) for k in node]
    return did_you_mean(parent, name, fields)


def did_you_mean(parent: str, name: str, fields: Sequence[str]) -> str:
    """``"; did you mean a.b?"`` for the known keys of node ``parent`` near ``name``, or ``""``."""
    close = difflib.get_close_matches(name, fields, n=2, cutoff=0.6)
    prefix = f"{parent}." if parent else ""
    return f"; did you mean {' or '.join(prefix + c for c in close)}?" if close else ""


def _schema_fields(node: Any) -> list[str]:
    """The field names of a typed node's dataclass (``[]`` for an untyped one)."""
    kind = node if isinstance(node, type) else OmegaConf.get_type(node)
    if kind is None or not dataclasses.is_dataclass(kind):
        return []
    return [f.name for f in dataclasses.fields(kind) if not f.name.startswith("_")]


def check_added_keys(cfg: DictConfig, added: Sequence[Override], conf_dir: str | Path) -> None:
    """Refuses ``+key=value`` (and ``++key=value``) where no schema of the chosen groups has
    ``key``: Hydra adds such a key without complaint, the run never reads it, and the typo ends
    up in config.yaml as if it had been used. A ``+group=option`` (``+experiment=...``) chooses
    a config and is not a key."""
    for override in added:
        key = override.key_or_group
        if "/" in key or (Path(conf_dir) / key.replace(".", "/")).is_dir():
            continue  # a config group chosen with +group=option
        parent_key, _, name = key.rpartition(".")
        parent = OmegaConf.select(cfg, parent_key) if parent_key else cfg
        if not isinstance(parent, DictConfig):
            continue  # below a value that is not a node: Hydra has refused it already
        fields = _schema_fields(parent)
        if not fields and OmegaConf.get_type(parent) is dict:
            continue  # an untyped node (a free-form dict of settings) takes any key
        if name in fields:
            continue
        raise ConfigError(
            key,
            f"no such setting, so +{key}= would be saved but never read"
            f"{did_you_mean(parent_key, name, fields)} "
            f"(`python -m pipelines.lifelong --help` lists the settings)",
        )


#: The config groups whose option names are checked before Hydra composes (``experiment``: the
#: presets of ``conf/experiment/``, chosen with ``+experiment=<name>``; ``method/mixture``:
#: LLIRL's environment-model families).
CHOICE_GROUPS = (
    "env", "method", "method/mixture", "learner", "logger", "schedule", "experiment",
)  # fmt: skip
#: Folders of a group that are groups of their own, not options (``method/mixture/``).
NESTED_GROUPS = {"method": ("mixture",)}
#: The environment-model settings that were keys of ``method`` and are now the
#: ``method/mixture`` group's: ``method.<old> -> (method.mixture.<new>, its family)``, read from
#: the families' schemas (the MLPs' ``hidden`` was ``model_hidden``).
MOVED_KEYS = {
    ("model_hidden" if f.name == "hidden" else f.name): (f.name, family)
    for family, schema in MIXTURE_SCHEMAS.items()
    for f in dataclasses.fields(schema)
    if not f.name.startswith("_")
}


def group_options(conf_dir: str | Path, group: str) -> list[str]:
    """The option names of a config group: YAML files below ``conf_dir/group``, without suffix
    (those of its nested groups left out)."""
    root = Path(conf_dir) / group
    nested = NESTED_GROUPS.get(group, ())
    return sorted(
        name
        for name in (p.relative_to(root).with_suffix("").as_posix() for p in root.rglob("*.yaml"))
        if name.split("/")[0] not in nested
    )


def check_group_choices(overrides: list[str], conf_dir: str | Path) -> None:
    """Refuses ``group=option`` overrides that name no option, listing the valid ones, and keys
    that moved, naming where they are now.

    Hydra reports an unknown option of a nested group (``env=navigation/maze``) without the list
    of options, so the entry points check the names first. Sweep values (``method=ca,llirl``)
    are checked one by one; sweep functions such as ``choice(...)`` are left to Hydra. The
    environment models' settings were ``method.<key>`` before the ``method/mixture`` group held
    them (:data:`MOVED_KEYS`); a command line that sets one the old way is told the new key.

    Raises:
        ConfigError: an option does not exist, or a key has moved.
    """
    for item in overrides:
        key, sep, value = item.lstrip("+~").partition("=")
        if not sep:
            continue
        _check_moved(key, value)
        if key not in CHOICE_GROUPS or "(" in value:
            continue
        valid = group_options(conf_dir, key)
        for option in filter(None, value.split(",")):
            if option not in valid:
                raise ConfigError(key, f"unknown option {option!r}; valid: {', '.join(valid)}")


def _check_moved(key: str, value: str) -> None:
    """Refuses ``method.mixture=<family>`` and ``method.<moved key>=...``, naming the new form."""
    if key == "method.mixture" and not value.startswith("{"):
        raise ConfigError(
            key, f"is a config group now: choose the family with method/mixture={value}"
        )
    if key in MOVED_SETTINGS:
        new = MOVED_SETTINGS[key]
        raise ConfigError(
            key, f"is LLIRL's setting now (auto: decided from the env): {new}={value}"
        )
    head, _, name = key.partition(".")
    if head == "method" and name in MOVED_KEYS:
        new, family = MOVED_KEYS[name]
        raise ConfigError(
            key,
            f"is a setting of the {family} environment models now: "
            f"method/mixture={family} method.mixture.{new}={value}",
        )


class ProgressBarHandler(logging.Handler):
    """A log handler that writes to stderr through tqdm, so that a warning does not print over
    the progress bar (a plain stream handler would cut the bar's line in two)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # logging must never raise
            self.handleError(record)
