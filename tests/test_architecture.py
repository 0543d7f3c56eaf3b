"""The house rules: no import cycle, the layers import downwards only, every module imports on
its own, no function longer than 60 lines, the method registry matches the configs."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import MISSING, OmegaConf

from llirl.methods.registry import METHODS, method_class
from tests.conftest import CONF, ROOT

PACKAGES = ("llirl", "pipelines")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imports_of(path: Path) -> set[str]:
    """Every project module ``path`` imports, anywhere in it (``TYPE_CHECKING`` blocks and
    function bodies included). ``from a.b import c`` names ``a.b.c`` when that is a module."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [
                f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES else node.module
                for a in node.names
            ]
        else:
            continue
        found |= {n for n in names if n in MODULES}
    return found


GRAPH = {name: imports_of(path) for name, path in MODULES.items()}


def test_the_import_graph_has_no_cycle():
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(GRAPH[node]):
            if state.get(nxt) == 1:
                cycle = [*path[path.index(nxt) :], nxt] if nxt in path else [node, nxt]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for module in sorted(GRAPH):
        if module not in state:
            visit(module, [module])


#: What each layer may import of the project (besides itself and the leaf modules below).
LEAVES = {"llirl._lazy", "llirl.choices", "llirl.errors", "llirl.rundir", "llirl.seeding"}
FORBIDDEN = {
    "llirl.rundir": ("llirl",),  # the standard library only
    "llirl.envs": ("llirl.methods", "llirl.trainer", "llirl.periods", "llirl.report"),
    "llirl.mixture": ("llirl.methods", "llirl.trainer", "llirl.periods", "llirl.report"),
    "llirl.periods": ("llirl.methods", "llirl.trainer", "llirl.report"),
    "llirl.methods": ("llirl.trainer", "llirl.report", "pipelines"),
    "llirl.report": ("llirl.trainer", "llirl.methods", "llirl.periods", "llirl.mixture"),
    "llirl.trainer": ("llirl.report", "pipelines"),
}


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_each_layer_imports_downwards_only(layer):
    bad = [
        f"{module} imports {target}"
        for module, targets in GRAPH.items()
        if module == layer or module.startswith(layer + ".")
        for target in targets
        if target not in LEAVES or layer == "llirl.rundir"
        if any(target == f or target.startswith(f + ".") for f in FORBIDDEN[layer])
    ]
    assert not bad, bad


def test_rundir_needs_the_standard_library_only():
    tree = ast.parse(MODULES["llirl.rundir"].read_text())
    roots = {
        (alias.name if isinstance(node, ast.Import) else node.module or "").split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    }
    assert roots <= set(sys.stdlib_module_names) | {"__future__"}, roots


def test_package_inits_import_nothing_eagerly():
    """A package ``__init__`` imports its submodules for type checkers only (PEP 562 exports)."""
    for name, path in MODULES.items():
        if path.name != "__init__.py" or name == "pipelines":
            continue
        tree = ast.parse(path.read_text())
        eager = [
            ast.unparse(node)
            for node in tree.body
            if isinstance(node, ast.ImportFrom)
            and (node.module or "").startswith(name + ".")
            and not (name == "llirl" and node.module == "llirl.schema")
        ]
        assert not eager, (name, eager)


def test_every_module_imports_first_and_alone():
    """Each module imported first in a fresh interpreter's project imports (torch stays loaded
    in between: the cost is the import system's, not torch's)."""
    script = (
        "import importlib, sys, torch\n"
        f"for name in {sorted(MODULES)!r}:\n"
        "    for key in [k for k in sys.modules if k.split('.')[0] in ('llirl', 'pipelines')]:\n"
        "        del sys.modules[key]\n"
        "    importlib.import_module(name)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.mark.slow
@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_imports_in_a_fresh_interpreter(module):
    proc = subprocess.run([sys.executable, "-c", f"import {module}"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_no_function_is_longer_than_60_lines():
    long = [
        f"{name}.{node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for name, path in MODULES.items()
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > 60
    ]
    assert not long, long


def test_the_method_registry_matches_conf_method():
    """Each method's name is its class's ``name`` and its config's ``name:`` (= the file's
    stem, what ``method=`` selects); every other config is a variant of a listed method."""
    from llirl.report.paper import METHOD_ORDER

    assert tuple(m for m in METHODS if m in METHOD_ORDER) == METHOD_ORDER  # the paper's order
    variants = []
    for path in sorted((CONF / "method").glob("*.yaml")):
        node = OmegaConf.load(path)
        assert node["name"] == path.stem, path
        if path.stem not in METHODS:
            variants.append(path.stem)
            assert "_target_" not in node, path  # a variant builds its base's class
            assert set(map(str, node.defaults)) & set(METHODS), (path, node.defaults)
            continue
        module, _, attr = str(node["_target_"]).rpartition(".")
        built = getattr(__import__(module, fromlist=[attr]), attr)
        assert built is method_class(path.stem) and built.name == path.stem, path
    assert set(METHODS) <= {p.stem for p in (CONF / "method").glob("*.yaml")}
    assert variants  # llirl_trunk, llirl_literal, ...


def _settings_table(page: Path, after: str | None = None) -> dict[str, str]:
    """``key -> default`` of the first ``| key | default | meaning |`` table of a docs page (with
    ``after``: the first one below the heading that names it)."""
    rows, inside, looking = {}, False, after is not None
    for line in page.read_text().splitlines():
        if looking:
            looking = not (line.startswith("#") and after in line)
            continue
        if line.startswith("| key | default |"):
            inside = True
            continue
        if inside and not line.startswith("|"):
            break
        if inside and line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            keys = [k.strip().strip("`") for k in cells[0].split(",")]
            values = [v.strip().strip("`") for v in cells[1].split(",")]
            if len(values) != len(keys):  # "as Robust": the defaults are another page's
                values = [cells[1]] * len(keys)
            rows.update(zip(keys, values, strict=True))
    return rows


def _as_written(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return "[" + ", ".join(_as_written(v) for v in value) + "]"
    return str(value)


def _yaml_settings(path: Path) -> dict[str, object]:
    """A config file's settings: its keys but the defaults list and the build keys."""
    node = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    return {k: v for k, v in node.items()
            if k not in ("defaults", "_target_", "_partial_", "name")}  # fmt: skip


def _assert_table_matches(table: dict[str, str], settings: dict[str, object]) -> None:
    assert set(table) == set(settings), set(table) ^ set(settings)
    for key, value in settings.items():
        written = table[key]
        if written == "as Robust":
            written = _settings_table(ROOT / "docs" / "methods" / "robust.md")[key]
        if isinstance(value, float) and not isinstance(value, bool):
            assert float(written) == value, (key, written, value)
        else:
            assert written == _as_written(value), (key, written, value)


@pytest.mark.parametrize("method", [m for m in METHODS if m != "ca"])
def test_the_docs_settings_tables_match_the_configs(method):
    """Every setting of ``conf/method/<name>.yaml`` is in its page's table, with its default."""
    settings = _yaml_settings(CONF / "method" / f"{method}.yaml")
    _assert_table_matches(_settings_table(ROOT / "docs" / "methods" / f"{method}.md"), settings)


@pytest.mark.parametrize("family", ["conjugate", "mlp"])
def test_the_docs_tables_of_the_mixture_families_match_their_configs(family):
    """Every setting of ``conf/method/mixture/<family>.yaml`` is in docs/methods/llirl.md's table
    under the heading ``method/mixture=<family>``, with its default."""
    settings = _yaml_settings(CONF / "method" / "mixture" / f"{family}.yaml")
    page = ROOT / "docs" / "methods" / "llirl.md"
    _assert_table_matches(_settings_table(page, after=f"method/mixture={family}"), settings)


@pytest.mark.parametrize(
    ("method", "schema"),
    [("ca", "CASchema"), ("llirl", "LLIRLSchema"), ("robust", "RobustSchema"),
     ("adaptive", "AdaptiveSchema"), ("maml", "MAMLSchema"),
     ("mixture/conjugate", "ConjugateMixtureSchema"), ("mixture/mlp", "MLPMixtureSchema")],
)  # fmt: skip
def test_the_method_schemas_type_the_yaml_and_hold_no_default(method, schema):
    """One home per default: ``conf/method/<name>.yaml`` (and each family of
    ``conf/method/mixture/``) holds every value, its schema only the types (every key of the
    yaml is a field, and no field has a value of its own); LLIRL's ``mixture`` is its group's."""
    import dataclasses

    import llirl.schema

    node = OmegaConf.load(CONF / "method" / f"{method}.yaml")
    settings = {k for k in OmegaConf.to_container(node, resolve=False) if k != "defaults"}
    if method == "llirl":
        assert {"mixture": "conjugate"} in node.defaults
        settings.add("mixture")
    fields = {f.name: f for f in dataclasses.fields(getattr(llirl.schema, schema))}
    assert settings == set(fields), settings ^ set(fields)
    for f in fields.values():
        assert f.default is MISSING and f.default_factory is dataclasses.MISSING, (schema, f.name)


def test_llirl_and_both_mixtures_default_to_the_method_config():
    """``LLIRL(...)``, ``EnvModelMixture(...)`` and ``MLPEnvMixture(...)`` built by hand default
    to what ``method=llirl`` runs with ``method/mixture=conjugate`` / ``mlp``: the method's keys
    (those every family shares among them) and the family's own; a key the config leaves to the
    env (``auto``) defaults to what an env that says nothing of itself gives."""
    import inspect

    from llirl.methods import LLIRL
    from llirl.methods.env_fit import fit_to_env
    from llirl.mixture import EnvModelMixture, MLPEnvMixture
    from llirl.report.groups import DISTANCE, RESOLUTION_CLUSTERS, TARGET_SPREAD

    settings = _yaml_settings(CONF / "method" / "llirl.yaml")
    families = {f: _yaml_settings(CONF / "method" / "mixture" / f"{f}.yaml")
                for f in ("conjugate", "mlp")}  # fmt: skip
    params = inspect.signature(LLIRL.__init__).parameters
    assert params["mixture"].default == "conjugate"
    assert params["explore"].default == "auto" and settings["explore"] == "auto"
    bare = fit_to_env(object())
    conjugate = {**settings, **families["conjugate"], "noise_dof": bare.noise_dof,
                 "prior_precision": bare.prior_precision,
                 "target_spread": bare.target_spread}  # fmt: skip
    mlp = {**settings, **families["mlp"]}
    for cls, expected, own in ((LLIRL, settings, settings),
                               (EnvModelMixture, conjugate, families["conjugate"]),
                               (MLPEnvMixture, mlp, families["mlp"])):  # fmt: skip
        params = inspect.signature(cls.__init__).parameters
        assert set(own) <= set(params), (cls.__name__, set(own) - set(params))
        for key in [k for k in expected if k in params]:
            default = params[key].default
            default = list(default) if isinstance(default, tuple) else default
            assert default == expected[key], (cls.__name__, key, default, expected[key])
    # the report back-fills runs made before the setting with the default's value
    assert families["conjugate"]["resolution_clusters"] == RESOLUTION_CLUSTERS
    assert families["conjugate"]["distance"] == DISTANCE
    assert families["conjugate"]["target_spread"] == TARGET_SPREAD


TOY_METHOD = '''
"""A toy method: every period restarts from the policy the run began with."""
import copy

from llirl.methods.base import LifelongMethod


class Restart(LifelongMethod):
    name = "restart"

    def __init__(self, *, keep_log_std: bool = False) -> None:
        super().__init__()
        self.keep_log_std = keep_log_std
        self.starts = 0

    def setup(self, run) -> None:
        super().setup(run)
        self.initial = copy.deepcopy(run.actor.state_dict())

    def on_period_start(self, period: int) -> None:
        state = dict(self.initial)
        if self.keep_log_std:
            state["log_std"] = self.run.actor.state_dict()["log_std"]
        self.run.actor.load_state_dict(state)
        self.starts += 1
'''


def test_a_new_method_is_a_module_and_a_config(tmp_path, monkeypatch):
    """What docs/architecture.md says adding a method takes: its module and its
    ``conf/method/<name>.yaml`` run it (the docs page and the registry entry are for the docs and
    for the tests that go over every method; a schema and ranges are optional)."""
    import shutil

    from hydra import compose, initialize_config_dir

    from llirl.trainer import build_run
    from tests.conftest import TINY

    (tmp_path / "toy_restart.py").write_text(TOY_METHOD)
    monkeypatch.syspath_prepend(str(tmp_path))
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    (conf / "method" / "restart.yaml").write_text(
        "_target_: toy_restart.Restart\nname: restart\nkeep_log_std: false\n"
    )
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[*TINY, "method=restart"])
    run = build_run(cfg, tmp_path / "run")
    summary = run.train()
    assert run.method.starts == 2 and summary["status"] == "complete"
    assert summary["method"] == "restart"
