"""The report pipeline on synthetic run directories with known numbers."""

from __future__ import annotations

import csv
import json
import logging
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from omegaconf import OmegaConf

from llirl.errors import ConfigError
from llirl.report import ReportSettings, build_report
from llirl.report.groups import MAX_SLUG, RunGroup, slug
from llirl.report.protocol import PROTOCOL_COLUMNS, Protocol, pooled_protocol, run_protocol
from llirl.report.runs import load_run
from llirl.report.stats import bootstrap_band, generator, iterations_to_threshold
from tests.commands import run_python_m
from tests.conftest import ROOT, compose_config

#: Four periods of three iterations: period means -2, -4, 0, -6; mean -3; se sqrt(20/3)/2.
RETURNS = np.array([[-3.0, -2.0, -1.0], [-5.0, -4.0, -3.0], [-1.0, 0.0, 1.0], [-7.0, -6.0, -5.0]])
SE = float(np.sqrt(20 / 3) / 2)  # 1.29
GOALS = [[0.4, 0.4], [-0.4, -0.4], [0.41, 0.39], [-0.3, 0.2]]

FAST = ["bootstrap=200", "formats=[png]"]


def make_run(
    root: Path,
    name: str,
    *,
    method: str = "ca",
    env: str = "navigation/goal",
    seed: int = 0,
    returns: np.ndarray = RETURNS,
    status: str = "complete",
    num_clusters: int | None = None,
    assignments: list[int] | None = None,
    method_settings: dict[str, Any] | None = None,
    episodes: int = 4,
    labels: list[int] | None = None,
    config_name: str | None = None,
) -> Path:
    """A run directory as ``pipelines.lifelong`` writes it (the contract of llirl.rundir);
    ``config_name``: the method config's name (``method=llirl_trunk``), ``method`` by default."""
    run_dir = root / name
    run_dir.mkdir(parents=True)
    np.save(run_dir / "returns.npy", returns)
    done = returns[np.isfinite(returns).all(axis=1)]  # the summary describes finished periods
    per_period = done.mean(axis=1)
    summary = {
        "method": method, "env": env, "seed": seed, "num_periods": returns.shape[0],
        "iterations": returns.shape[1], "episodes": episodes, "mean_return": float(done.mean()),
        "se_return": float(per_period.std(ddof=1) / np.sqrt(per_period.shape[0])),
        "jumpstart_return": float(done[:, 0].mean()),
        "final_return": float(done[:, -1].mean()), "num_clusters": num_clusters,
        "assignments": assignments, "tasks": GOALS[: returns.shape[0]], "labels": labels,
        "env_steps": 100,
        "wall_time_s": 1.0, "status": status,
    }  # fmt: skip
    (run_dir / "summary.json").write_text(json.dumps(summary))
    config = {
        "env": {"name": env, "horizon": 100},
        "method": {"name": config_name or method, **(method_settings or {})},
        "seed": seed,
        "schedule": {"num_periods": None, "tasks_file": None},
        "train": {"iterations": returns.shape[1], "episodes": episodes},
    }
    OmegaConf.save(OmegaConf.create(config), run_dir / "config.yaml")
    return run_dir


def report(tmp_path: Path, *overrides: str, out: str = "out") -> tuple[Path, Any]:
    """Builds the report of ``tmp_path / 'runs'`` from the real ``conf/report.yaml``."""
    cfg = compose_config(
        f"runs={tmp_path / 'runs'}", f"out={tmp_path / out}", *FAST, *overrides,
        config_name="report",
    )  # fmt: skip
    return tmp_path / out, build_report(ReportSettings.from_config(cfg))


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def row_of(table: str, label: str) -> list[str]:
    """The cells of the first Markdown table row named ``label``."""
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells[0] == label:
            return cells
    raise AssertionError(f"no row {label!r} in\n{table}")


def test_table_has_known_means_se_and_the_paper_numbers(tmp_path):
    make_run(tmp_path / "runs", "ca")
    make_run(tmp_path / "runs", "llirl", method="llirl", returns=RETURNS + 1.0, num_clusters=2,
             assignments=[1, 2, 1, 2])  # fmt: skip
    out, built = report(tmp_path)
    table = (out / "table.md").read_text()
    assert table == built.table
    # the paper's numbers, in brackets: these runs are not of the paper's protocol
    assert row_of(table, "ca")[1:3] == [f"-3.00 ± {SE:.2f}", "(-33.82)"]
    assert row_of(table, "llirl")[1:3] == [f"-2.00 ± {SE:.2f}", "(-11.36)"]
    assert "in brackets beside a row of another protocol" in table
    assert "over the run's T per-period means" in table  # one seed: se over periods
    assert "Protocol of every cell: 4 periods x 3 iterations x 4 episodes per iteration" in table
    rows = {r["method"]: r for r in read_csv(out / "table.csv")}
    ca = rows["ca"]
    assert float(ca["mean_return"]) == pytest.approx(-3.0)
    assert float(ca["se_return"]) == pytest.approx(SE)
    assert float(ca["jumpstart_return"]) == pytest.approx(-4.0)
    assert float(ca["final_return"]) == pytest.approx(-2.0)
    assert ca["se_over"] == "periods" and float(ca["paper_return"]) == -33.82
    # llirl's default threshold is CA's final return (-2): periods reach it at 2, never (3), 1, 3.
    assert float(ca["threshold"]) == pytest.approx(-2.0)
    assert float(rows["llirl"]["time_to_threshold"]) == pytest.approx((1 + 3 + 1 + 3) / 4)


def test_several_seeds_average_and_take_the_error_over_seeds(tmp_path):
    for seed, shift in enumerate((0.0, -2.0, -4.0)):
        make_run(tmp_path / "runs", f"ca_{seed}", seed=seed, returns=RETURNS + shift)
    out, _ = report(tmp_path)
    expected_se = np.std([-3.0, -5.0, -7.0], ddof=1) / np.sqrt(3)
    assert row_of((out / "table.md").read_text(), "ca")[1] == f"-5.00 ± {expected_se:.2f}"
    (row,) = read_csv(out / "table.csv")
    assert row["seeds"] == "0;1;2" and row["se_over"] == "seeds"
    assert float(row["se_return"]) == pytest.approx(expected_se)


def test_cluster_table_counts_and_labels_variants_by_setting(tmp_path):
    runs = tmp_path / "runs"
    for zeta, counts in ((0.5, (3, 5)), (2.0, (7, 7))):
        settings = {"zeta": zeta, "window": 4}
        for seed, count in enumerate(counts):
            make_run(runs, f"z{zeta}_s{seed}", method="llirl", seed=seed, num_clusters=count,
                     assignments=[1, 2, 1, 2], method_settings=settings)  # fmt: skip
    make_run(runs, "ca", method_settings={})
    out, built = report(tmp_path)
    rows = {r["method"]: r for r in read_csv(out / "clusters.csv")}
    assert set(rows) == {"ca", "llirl (zeta=0.5)", "llirl (zeta=2)"}
    assert float(rows["llirl (zeta=0.5)"]["num_clusters"]) == 4.0
    assert rows["llirl (zeta=0.5)"]["num_clusters_per_seed"] == "3;5"
    assert rows["llirl (zeta=2)"]["num_clusters_per_seed"] == "7;7"
    assert rows["ca"]["num_clusters"] == "1.0"
    assert rows["llirl (zeta=2)"]["paper_num_clusters"] == "6"
    assert row_of(built.clusters, "llirl (zeta=0.5)")[2:6] == ["4 x 3 x 4", "2", "0, 1", "4 (3, 5)"]


def test_a_variant_config_is_a_row_named_after_it_and_its_files_are_named_short(tmp_path):
    runs = tmp_path / "runs"
    base = {
        "zeta": 1.0,
        "shared": [],
        "likelihood": "ess",
        "explore": None,
        "mixture": {"_target_": "llirl.mixture.EnvModelMixture", "noise_dof": 4},
    }
    variant = base | {
        "shared": ["trunk", "log_std"],
        "likelihood": "episode",
        "explore": "uniform",
        "graft": [],
        "start": "compare",
        "mixture": {
            "_target_": "llirl.mixture.MLPEnvMixture",
            "noise_dof": None,
            "hidden": [64, 64],
            "model_lr": 0.001,
            "em_steps": 5,
        },
    }
    for seed in (0, 1):
        for name, settings in (("llirl", base), ("llirl_trunk", variant)):
            make_run(
                runs,
                f"{name}_s{seed}",
                method="llirl",
                config_name=name,
                seed=seed,
                num_clusters=2,
                assignments=[1, 2, 1, 2],
                method_settings=settings,
            )
    make_run(
        runs,
        "zeta2_s0",
        method="llirl",
        num_clusters=3,
        assignments=[1, 2, 3, 2],
        method_settings=base | {"zeta": 2.0},
    )
    out, _ = report(tmp_path)
    rows = {r["method"] for r in read_csv(out / "clusters.csv")}
    assert rows == {"llirl (zeta=1)", "llirl (zeta=2)", "llirl_trunk"}
    assert max(len(p.name) for p in out.iterdir()) < 140


def test_a_long_slug_is_cut_and_stays_unique():
    first, second = "llirl (" + "x=1, " * 60 + "y=1)", "llirl (" + "x=1, " * 60 + "y=2)"
    assert len(slug(first)) <= MAX_SLUG and len(slug(second)) <= MAX_SLUG
    assert slug(first) != slug(second)
    assert slug("llirl (zeta=0.5)") == "llirl_zeta-0.5"
    assert slug("llirl (zeta=0.5, window=2)") == "llirl_zeta-0.5_window-2"


def test_bootstrap_bands_are_reproducible_with_a_seed():
    rng = np.random.default_rng(5)
    curves = [rng.normal(size=(20, 6)), rng.normal(size=(15, 6))]
    first = bootstrap_band(curves, generator(0, "navigation/goal", "ca"), resamples=300)
    again = bootstrap_band(curves, generator(0, "navigation/goal", "ca"), resamples=300)
    other = bootstrap_band(curves, generator(1, "navigation/goal", "ca"), resamples=300)
    assert np.array_equal(first.low, again.low) and np.array_equal(first.high, again.high)
    assert not np.array_equal(first.low, other.low)
    assert np.allclose(first.mean, np.mean([c.mean(axis=0) for c in curves], axis=0))
    assert (first.low < first.mean).all() and (first.mean < first.high).all()
    flat = bootstrap_band([np.ones((5, 3))], generator(0), resamples=50)
    assert np.array_equal(flat.low, flat.high)


def test_report_bands_follow_the_seed_setting(tmp_path):
    noisy = RETURNS + np.random.default_rng(0).normal(size=RETURNS.shape)
    make_run(tmp_path / "runs", "ca", returns=noisy)
    out_a, _ = report(tmp_path, "seed=3", out="a")
    out_b, _ = report(tmp_path, "seed=3", out="b")
    out_c, _ = report(tmp_path, "seed=4", out="c")
    curves = "curves_navigation_goal.csv"
    assert (out_a / curves).read_bytes() == (out_b / curves).read_bytes()
    assert (out_a / curves).read_bytes() != (out_c / curves).read_bytes()


def test_figures_in_both_formats_byte_identical_across_invocations(tmp_path):
    runs = tmp_path / "runs"
    make_run(runs, "ca")
    make_run(runs, "llirl", method="llirl", num_clusters=2, assignments=[1, 2, 1, 2])
    make_run(runs, "maml_puddle", method="maml", env="navigation/puddle")
    overrides = ("cluster_periods=[2,4,9]", "formats=[png,svg]")
    out_a, built = report(tmp_path, *overrides, out="a")
    out_b, _ = report(tmp_path, *overrides, out="b")
    names = sorted(p.name for p in out_a.iterdir())
    assert names == sorted(p.name for p in out_b.iterdir())
    for name in names:
        assert (out_a / name).read_bytes() == (out_b / name).read_bytes(), name
    stems = [f"{kind}_{env}" for kind in ("curves", "periods", "jumpstart", "time_to_threshold")
             for env in ("navigation_goal", "navigation_puddle")]  # fmt: skip
    stems.append("clusters_map_llirl_goal_s0")  # LLIRL on Type I only
    for stem in stems:
        assert (out_a / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in (out_a / f"{stem}.svg").read_bytes()
    assert not any("clusters_map_ca" in n or "maml" in n for n in names if "map" in n)
    assert b"<dc:date>" not in (out_a / "curves_navigation_goal.svg").read_bytes()
    assert {p.name for p in built.files} == set(names)


def test_one_directory_without_brackets_and_a_multirun_tree(tmp_path):
    make_run(tmp_path / "runs" / "2026-12-12" / "10-00-00", "0")
    make_run(tmp_path / "runs" / "2026-12-12" / "10-00-00", "1", seed=1)
    single = make_run(tmp_path / "other", "run")
    out, built = report(tmp_path)  # runs=<dir>: one string, searched recursively
    assert built.num_runs == 2
    cfg = compose_config(f"runs=[{tmp_path / 'runs'},{single}]", f"out={out}",
                         "formats=[png]", *FAST, config_name="report")  # fmt: skip
    assert build_report(ReportSettings.from_config(cfg)).num_runs == 3


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("formats=[png,gif]", "formats"),
        ("bootstrap=0", "bootstrap"),
        ("confidence=1.5", "confidence"),
        ("threshold=high", "threshold"),
        ("cluster_periods=[0]", "cluster_periods"),
        ("seed=-1", "seed"),
    ],
)
def test_bad_settings_name_the_setting(tmp_path, override, key):
    make_run(tmp_path / "runs", "ca")
    with pytest.raises(ConfigError) as err:
        report(tmp_path, override)
    assert err.value.key == key
    assert not (tmp_path / "out").exists()


def test_bad_directories_name_runs(tmp_path):
    (tmp_path / "runs").mkdir()
    with pytest.raises(ConfigError, match="no run directory") as err:
        report(tmp_path)
    assert err.value.key == "runs"
    cfg = compose_config(f"runs={tmp_path / 'nope'}", config_name="report")
    with pytest.raises(ConfigError, match="does not exist"):
        build_report(ReportSettings.from_config(cfg))
    with pytest.raises(ConfigError, match="runs: missing"):
        ReportSettings.from_config(compose_config(config_name="report"))
    make_run(tmp_path / "runs", "broken")
    (tmp_path / "runs" / "broken" / "summary.json").write_text('{"method": "ca"}')
    with pytest.raises(ConfigError, match="lacks env"):
        report(tmp_path)
    assert not (tmp_path / "out").exists()


def test_incomplete_runs_are_skipped_unless_asked_for(tmp_path, caplog):
    runs = tmp_path / "runs"
    make_run(runs, "ca")
    partial = RETURNS.copy()
    partial[2:] = np.nan  # two of four periods finished
    make_run(runs, "maml", method="maml", returns=partial, status="interrupted")
    with caplog.at_level(logging.WARNING, logger="llirl.report"):
        _, built = report(tmp_path, out="a")
    assert built.num_runs == 1 and "status 'interrupted'" in caplog.text
    out, built = report(tmp_path, "include_incomplete=true", out="b")
    maml = next(r for r in read_csv(out / "table.csv") if r["method"] == "maml")
    assert built.num_runs == 2 and float(maml["mean_return"]) == pytest.approx(partial[:2].mean())
    (runs / "ca" / "summary.json").unlink()
    with pytest.raises(ConfigError, match="include_incomplete=true"):
        report(tmp_path, out="c")


def test_iterations_to_threshold_counts_never_as_iterations(tmp_path):
    assert iterations_to_threshold(RETURNS, -2.5).tolist() == [2, 3, 1, 3]
    make_run(tmp_path / "runs", "ca")
    out, _ = report(tmp_path, "threshold={navigation/goal:-2.5}")
    (row,) = read_csv(out / "table.csv")
    assert float(row["threshold"]) == -2.5 and float(row["time_to_threshold"]) == 2.25
    with pytest.raises(ConfigError, match="navigation/gaol") as err:
        report(tmp_path, "threshold={navigation/gaol:-2.5}", out="typo")
    assert err.value.key == "threshold"


def test_command_line_writes_only_the_report(tmp_path):
    make_run(tmp_path / "runs", "ca")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HYDRA_FULL_ERROR": "0"}
    command = ["pipelines.report", "runs=[runs]", "out=rep", "bootstrap=50"]
    proc = run_python_m(*command, cwd=tmp_path, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "| ca |" in proc.stdout and "-33.82" in proc.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep", "runs"]  # no Hydra folders
    assert (tmp_path / "rep" / "curves_navigation_goal.svg").is_file()
    proc = run_python_m("pipelines.report", "runs=missing", "out=bad", cwd=tmp_path, env=env,
                        timeout=120)  # fmt: skip
    assert proc.returncode == 2 and "runs: missing does not exist" in proc.stderr
    assert not (tmp_path / "bad").exists()


#: A second protocol: two periods of two iterations, of eight episodes each.
SHORT = RETURNS[:2, :2]
SHORT_PROTOCOL = ("2", "2", "8")


def protocol_of(row: dict[str, str]) -> tuple[str, ...]:
    return tuple(row[c] for c in PROTOCOL_COLUMNS[:3])


def test_every_csv_row_names_its_protocol_and_n_and_protocols_are_rows_apart(tmp_path):
    runs = tmp_path / "runs"
    for seed in (0, 1):
        make_run(runs, f"ca_{seed}", seed=seed, returns=RETURNS + seed)
        make_run(runs, f"ca_short_{seed}", seed=seed, returns=SHORT - 10.0 * seed, episodes=8)
        make_run(runs, f"llirl_{seed}", method="llirl", seed=seed, returns=RETURNS + 1.0,
                 num_clusters=2, assignments=[1, 2, 1, 2], labels=[0, 1, 0, 1])  # fmt: skip
    out, built = report(tmp_path)
    for name in ("table", "clusters", "multiseed", "continual"):
        rows = read_csv(out / f"{name}.csv")
        assert rows, name
        for row in rows:
            assert protocol_of(row) in {("4", "3", "4"), SHORT_PROTOCOL}, (name, row)
            assert row["n"] == "2", (name, row)
    ca = [r for r in read_csv(out / "table.csv") if r["method_name"] == "ca"]
    by_protocol = {protocol_of(r): r for r in ca}
    assert len(ca) == 2 and set(by_protocol) == {("4", "3", "4"), SHORT_PROTOCOL}
    # each row is the mean of its own protocol's runs only
    assert float(by_protocol[SHORT_PROTOCOL]["mean_return"]) == pytest.approx(SHORT.mean() - 5.0)
    assert float(by_protocol[("4", "3", "4")]["mean_return"]) == pytest.approx(-2.5)
    assert by_protocol[SHORT_PROTOCOL]["runs"].count("ca_short_") == 2
    header = built.table.splitlines()[built.table.splitlines().index("## Mean return") + 2]
    assert header.startswith("| method | protocol |")
    assert "| 2 x 2 x 8 |" in built.table and "| 4 x 3 x 4 |" in built.table
    for name in ("multiseed", "continual"):
        assert "| env | method | protocol | n |" in (out / f"{name}.md").read_text()


def test_a_row_across_environments_is_split_by_protocol(tmp_path):
    runs = tmp_path / "runs"
    make_run(runs, "ca_goal")
    make_run(runs, "ca_puddle", env="navigation/puddle", returns=SHORT, episodes=8)
    out, built = report(tmp_path)
    ca_rows = [[c.strip() for c in line.strip("|").split("|")]
               for line in built.table.splitlines() if line.startswith("| ca |")]  # fmt: skip
    short_row, long_row = ca_rows[:2]  # the mean-return table's, fewer periods first
    # method, protocol, Type I, paper, Type II, paper: each row holds its protocol's cells only
    assert long_row[1] == "4 x 3 x 4" and long_row[2].startswith("-3.00") and long_row[4] == ""
    assert short_row[1] == "2 x 2 x 8" and short_row[2] == "" and short_row[4] != ""
    rows = {r["env"]: protocol_of(r) for r in read_csv(out / "table.csv")}
    assert rows == {"navigation/goal": ("4", "3", "4"), "navigation/puddle": SHORT_PROTOCOL}


def test_runs_of_different_protocols_are_refused_as_one_row(tmp_path):
    paper = make_run(tmp_path, "paper", returns=np.zeros((50, 100)), episodes=16)
    quick = make_run(tmp_path, "quick", seed=1, returns=np.zeros((10, 10)), episodes=16)
    runs = (load_run(paper), load_run(quick))
    assert run_protocol(runs[0]) == Protocol(50, 100, 16)
    with pytest.raises(ConfigError, match="runs of different protocols cannot be pooled") as err:
        RunGroup(label="ca", method="ca", env="navigation/goal", runs=runs)
    message = str(err.value)
    assert err.value.key == "runs" and "ca on navigation/goal" in message
    assert f"{paper} (50 periods x 100 iterations x 16 episodes)" in message
    assert f"{quick} (10 periods x 10 iterations x 16 episodes)" in message
    with pytest.raises(ConfigError, match="cannot be pooled"):
        pooled_protocol(runs)
    assert pooled_protocol(runs[:1]) == Protocol(50, 100, 16)


def test_the_protocol_falls_back_to_the_configuration(tmp_path):
    run_dir = make_run(tmp_path, "old")
    summary = json.loads((run_dir / "summary.json").read_text())
    del summary["num_periods"], summary["episodes"]
    (run_dir / "summary.json").write_text(json.dumps(summary))
    # config.yaml: train.episodes 4, schedule.num_periods null (T from a tasks file: unknown)
    assert run_protocol(load_run(run_dir)) == Protocol(None, 3, 4)
    assert Protocol(None, 3, 4).short() == "? x 3 x 4"


def test_settings_that_do_not_change_results_do_not_split_rows(tmp_path):
    """Runs of one sweep made before and after ``checkpoint.keep`` (and MAML's
    ``pretrain_checkpoint_s``) existed are one row: every key a run may change on resume."""
    for seed in (0, 1):
        path = make_run(tmp_path / "runs", f"maml_{seed}", seed=seed, method="maml")
        if seed:
            config = OmegaConf.load(path / "config.yaml")
            config.checkpoint = {"keep": 2}
            config.method.pretrain_checkpoint_s = 60
            OmegaConf.save(config, path / "config.yaml")
    out, _ = report(tmp_path)
    (row,) = read_csv(out / "table.csv")
    assert row["seeds"] == "0;1" and row["method"] == "maml"


#: A sweep over two mixture settings: the row labels a user's own sweep gives, long enough to
#: crowd a legend or a bar chart's tick labels.
SWEEP = {
    "mixture": {"resolution": 0.15, "distance": "joint", "resolution_clusters": 0},
}
SWEEP_OTHER = {
    "mixture": {"resolution": 0.25, "distance": "shared", "resolution_clusters": 3},
}


@pytest.mark.parametrize("labels", ["methods", "a sweep's settings"])
def test_no_text_of_any_figure_is_cut_nor_its_axes_squeezed(tmp_path, monkeypatch, labels):
    """Every figure keeps its text inside its edges and its axes a readable size (constrained
    layout gives up, with a warning, when a legend or tick labels leave the axes no room),
    with the methods' short names and with the long labels of a sweep over settings."""
    import warnings

    import llirl.report.build as build
    from llirl.report.figures import text_outside

    cut: dict[str, list[str]] = {}
    squeezed: dict[str, list[tuple[float, float]]] = {}
    save = build.save_figure

    def checked(fig, stem, formats):
        cut[stem.name] = text_outside(fig)
        sizes = [(ax.get_position().width, ax.get_position().height) for ax in fig.axes
                 if ax.get_label() != "<colorbar>"]  # fmt: skip
        squeezed[stem.name] = [size for size in sizes if min(size) < 0.3]
        return save(fig, stem, formats)

    monkeypatch.setattr(build, "save_figure", checked)
    for seed in (0, 1):
        if labels == "methods":
            make_run(tmp_path / "runs", f"ca{seed}", seed=seed)
            make_run(tmp_path / "runs", f"llirl{seed}", method="llirl", seed=seed,
                     returns=RETURNS + 1.0, num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
            continue
        for name, settings, shift in (("a", SWEEP, 0.0), ("b", SWEEP_OTHER, 1.0)):
            make_run(tmp_path / "runs", f"{name}{seed}", method="llirl", seed=seed,
                     returns=RETURNS + shift, num_clusters=2, assignments=[1, 2, 1, 2],
                     method_settings={"zeta": 1e-9, **settings})  # fmt: skip
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*constrained_layout not applied.*")
        report(tmp_path)
    kinds = {name.split("_navigation")[0].split("_llirl")[0] for name in cut}
    assert {"curves", "periods", "clusters_map", "time_to_threshold", "jumpstart"} <= kinds
    assert not any(cut.values()), {k: v for k, v in cut.items() if v}
    assert not any(squeezed.values()), {k: v for k, v in squeezed.items() if v}


def test_identical_rows_are_said_to_be_identical(tmp_path):
    from llirl.report.figures import hidden_labels

    make_run(tmp_path / "runs", "ca")
    make_run(tmp_path / "runs", "llirl", method="llirl", num_clusters=4, assignments=[1, 2, 3, 4])
    _, built = report(tmp_path)
    assert "Identical returns, run for run (`returns.npy` equal): ca and llirl on Type I" in (
        built.table
    )
    lines = {"ca": np.array([1.0, np.nan]), "llirl": np.array([1.0, np.nan]), "x": np.ones(2)}
    assert hidden_labels(lines) == {"ca": "ca", "llirl": "llirl (= ca, hidden under it)", "x": "x"}


def test_a_run_made_before_a_setting_existed_pools_with_its_default(tmp_path):
    """A run whose config predates ``method.start_margin`` / ``method.mixture.candidates``
    computed as their defaults (a constant margin of 1; at most 64 clusters): one row."""
    old = {"zeta": 1e-9, "mixture": {"resolution": 0.15}}
    new = {"zeta": 1e-9, "start_margin": 1.0, "mixture": {"resolution": 0.15, "candidates": 64}}
    make_run(tmp_path / "runs", "old", method="llirl", seed=0, method_settings=old,
             num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
    make_run(tmp_path / "runs", "new", method="llirl", seed=1, method_settings=new,
             num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
    _, built = report(tmp_path)
    assert row_of(built.clusters, "llirl")[3] == "2"  # n: both seeds in one row


@pytest.mark.parametrize(("clusters", "rows"), [(3, 1), (4, 2)])
def test_a_run_made_before_the_growing_resolution_pools_only_within_its_clusters(
    tmp_path, clusters, rows
):
    """Before ``method.mixture.resolution_clusters`` the resolution was fixed; a run that never
    passed the default's 3 clusters computed as the default does (one row), one of 4 did not."""
    old = {"zeta": 1e-9, "mixture": {"resolution": 0.15, "distance": "joint"}}
    new = {"zeta": 1e-9, "mixture": {"resolution": 0.15, "distance": "joint",
                                     "resolution_clusters": 3}}  # fmt: skip
    labels = list(range(1, clusters + 1))
    make_run(tmp_path / "runs", "old", method="llirl", seed=0, method_settings=old,
             num_clusters=clusters, assignments=labels)  # fmt: skip
    make_run(tmp_path / "runs", "new", method="llirl", seed=1, method_settings=new,
             num_clusters=clusters, assignments=labels)  # fmt: skip
    _, built = report(tmp_path)
    names = [line.strip("|").split("|")[0].strip() for line in built.clusters.splitlines()]
    assert sum(name.startswith("llirl") for name in names) == rows


@pytest.mark.parametrize(("resolution", "distance", "rows"),
                         [(0.0, "shared", 1), (0.0, "joint", 1), (0.15, "shared", 2)])  # fmt: skip
def test_a_run_made_before_the_joint_distance_pools_only_where_no_distance_was_read(
    tmp_path, resolution, distance, rows
):
    """Without a resolution no distance is read, so a run that predates
    ``method.mixture.distance`` computed as any distance does and pools with the runs of every
    distance; with one it was judged by the fits' distance: a row of its own."""
    old = {"zeta": 1e-9, "mixture": {"resolution": resolution}}
    new = {"zeta": 1e-9, "mixture": {"resolution": resolution, "distance": distance}}
    make_run(tmp_path / "runs", "old", method="llirl", seed=0, method_settings=old,
             num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
    make_run(tmp_path / "runs", "new", method="llirl", seed=1, method_settings=new,
             num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
    _, built = report(tmp_path)
    labels = [line.strip("|").split("|")[0].strip() for line in built.clusters.splitlines()]
    assert sum(label.startswith("llirl") for label in labels) == rows


@pytest.mark.parametrize(("env", "rows"), [("navigation/goal", 1), ("locomotion/hopper_vel", 2)])
def test_a_run_made_before_the_tasks_spread_pools_only_where_the_env_gives_none(
    tmp_path, env, rows
):
    """Before ``method.mixture.target_spread`` the resolution was a share of the targets'
    spread (``null``), which ``auto`` still is on an env that says nothing of its tasks' spread
    (navigation): one row there; a locomotion env gives one, so its old run is a row of its own."""
    old = {"zeta": 1e-9, "mixture": {"resolution": 0.15}}
    new = {"zeta": 1e-9, "mixture": {"resolution": 0.15, "target_spread": "auto"}}
    make_run(tmp_path / "runs", "old", method="llirl", env=env, seed=0, method_settings=old,
             num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
    make_run(tmp_path / "runs", "new", method="llirl", env=env, seed=1, method_settings=new,
             num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
    _, built = report(tmp_path)
    labels = [line.strip("|").split("|")[0].strip() for line in built.clusters.splitlines()]
    assert sum(label.startswith("llirl") for label in labels) == rows


@pytest.mark.parametrize(("env", "rows"), [("navigation/goal", 1), ("locomotion/hopper_vel", 2)])
def test_target_spread_null_and_auto_pool_where_they_compute_alike(tmp_path, env, rows):
    """On navigation, which gives no spread, ``target_spread: null`` is what ``auto`` computes:
    one row; on a locomotion env the two are different experiments."""
    for seed, spread in enumerate((None, "auto")):
        mixture = {"resolution": 0.15, "target_spread": spread}
        make_run(tmp_path / "runs", f"r{seed}", method="llirl", env=env, seed=seed,
                 method_settings={"zeta": 1e-9, "mixture": mixture}, num_clusters=2,
                 assignments=[1, 2, 1, 2])  # fmt: skip
    _, built = report(tmp_path)
    labels = [line.strip("|").split("|")[0].strip() for line in built.clusters.splitlines()]
    assert sum(label.startswith("llirl") for label in labels) == rows


def test_runs_without_a_resolution_pool_whatever_the_settings_they_never_read(tmp_path):
    """``resolution: 0`` reads neither a distance nor ``resolution_clusters``: two such runs
    that differ only there make one row; two at a resolution that differ there make two."""
    for resolution, rows in ((0.0, 1), (0.15, 2)):
        root = tmp_path / str(resolution)
        for seed, (distance, clusters) in enumerate((("joint", 0), ("shared", 3))):
            mixture = {"resolution": resolution, "distance": distance,
                       "resolution_clusters": clusters}  # fmt: skip
            make_run(root / "runs", f"r{seed}", method="llirl", seed=seed,
                     method_settings={"zeta": 1e-9, "mixture": mixture}, num_clusters=2,
                     assignments=[1, 2, 1, 2])  # fmt: skip
        _, built = report(root)
        labels = [line.strip("|").split("|")[0].strip() for line in built.clusters.splitlines()]
        assert sum(label.startswith("llirl") for label in labels) == rows


def test_a_report_removes_what_an_earlier_report_wrote_there_and_nothing_else(tmp_path):
    """A row that is gone takes its figures with it; a file of the user's and a manifest line
    pointing outside the directory are left alone."""
    from llirl.report.build import MANIFEST

    for seed in (0, 1):
        make_run(tmp_path / "runs", f"ca{seed}", seed=seed)
        make_run(tmp_path / "runs", f"llirl{seed}", method="llirl", seed=seed,
                 num_clusters=2, assignments=[1, 2, 1, 2])  # fmt: skip
    out, first = report(tmp_path)
    assert not first.removed
    listed = (out / MANIFEST).read_text().splitlines()
    assert "table.md" in listed and "clusters_map_llirl_goal_s1.png" in listed
    assert sorted(line for line in listed if not line.startswith("#")) == sorted(
        p.relative_to(out).as_posix() for p in first.files if p.name != MANIFEST
    )
    (out / "notes.md").write_text("mine")
    outside = tmp_path / "outside.txt"
    outside.write_text("not the report's")
    with open(out / MANIFEST, "a") as f:
        f.write(f"../outside.txt\n{outside}\n")

    shutil.rmtree(tmp_path / "runs" / "llirl1")  # seed 1 of LLIRL is gone
    _, second = report(tmp_path)
    assert {p.name for p in second.removed} == {"clusters_map_llirl_goal_s1.png"}
    assert not (out / "clusters_map_llirl_goal_s1.png").exists()
    assert (out / "clusters_map_llirl_goal_s0.png").exists()
    assert (out / "notes.md").read_text() == "mine" and outside.read_text() == "not the report's"
    assert "../outside.txt" not in (out / MANIFEST).read_text()
