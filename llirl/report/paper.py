"""The published numbers the report sets beside a project's runs.

Wang, Chen and Dong, "Lifelong Incremental Reinforcement Learning with Online Bayesian
Inference", IEEE TNNLS 2021. Table 2 (navigation) and Table 4 (locomotion) give the average
return over all iterations of one run of T = 50 periods; their captions give LLIRL's number of
clusters, which is also what Table 3 says suffices (4 to 6 on navigation). The numbers are kept
here as data, in one place, so that a table, a figure and a test all read the same values.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The paper's method names, keyed by the project's ``method.name``.
PAPER_METHODS: dict[str, str] = {
    "ca": "CA",
    "robust": "Robust",
    "adaptive": "Adaptive",
    "maml": "MAML",
    "llirl": "LLIRL",
}

#: The order of the paper's tables; methods not listed follow in alphabetical order.
METHOD_ORDER: tuple[str, ...] = tuple(PAPER_METHODS)

#: What the paper calls each environment (its Types I-III and its locomotion tasks).
ENV_TITLES: dict[str, str] = {
    "navigation/goal": "Type I (goal)",
    "navigation/puddle": "Type II (puddles)",
    "navigation/both": "Type III (both)",
    "locomotion/hopper_vel": "Hopper",
    "locomotion/halfcheetah_vel": "HalfCheetah",
    "locomotion/ant_vel": "Ant",
}

#: The order of the paper's columns; environments not listed follow in alphabetical order.
ENV_ORDER: tuple[str, ...] = tuple(ENV_TITLES)


@dataclass(frozen=True)
class PaperTable:
    """One published table: the average return of each method on each environment.

    Args:
        name: how the paper names the table (``"Table 2"``).
        returns: ``{method: {env: mean return}}``, keys as the project spells them.
        num_clusters: LLIRL's number of clusters per environment, from the caption.
    """

    name: str
    returns: dict[str, dict[str, float]]
    num_clusters: dict[str, int]


_NAV = ("navigation/goal", "navigation/puddle", "navigation/both")
_LOCO = ("locomotion/hopper_vel", "locomotion/halfcheetah_vel", "locomotion/ant_vel")


def _by_env(envs: tuple[str, ...], rows: dict[str, tuple[float, float, float]]) -> dict:
    return {method: dict(zip(envs, values, strict=True)) for method, values in rows.items()}


TABLE_2 = PaperTable(
    name="Table 2",
    returns=_by_env(
        _NAV,
        {
            "ca": (-33.82, -33.98, -32.07),
            "robust": (-24.26, -32.64, -25.69),
            "adaptive": (-31.56, -31.41, -30.49),
            "maml": (-20.31, -29.17, -22.21),
            "llirl": (-11.36, -22.46, -15.63),
        },
    ),
    num_clusters=dict(zip(_NAV, (6, 4, 5), strict=True)),
)

TABLE_4 = PaperTable(
    name="Table 4",
    returns=_by_env(
        _LOCO,
        {
            "ca": (11.19, -37.70, 57.78),
            "robust": (30.85, -34.23, 8.70),
            "adaptive": (22.39, -34.13, 51.46),
            "maml": (6.37, -28.23, 63.81),
            "llirl": (62.17, -16.28, 79.02),
        },
    ),
    num_clusters=dict.fromkeys(_LOCO, 4),
)

PAPER_TABLES: tuple[PaperTable, ...] = (TABLE_2, TABLE_4)

#: The protocol of the paper's runs, ``(T, iterations, episodes)``, per environment: its numbers
#: are comparable with runs of the same protocol only.
PAPER_PROTOCOLS: dict[str, tuple[int, int, int]] = {
    **dict.fromkeys(_NAV, (50, 100, 16)),
    "locomotion/hopper_vel": (50, 200, 16),
    "locomotion/halfcheetah_vel": (50, 500, 16),
    "locomotion/ant_vel": (50, 500, 16),
}

#: Averages of the outputs the authors' repository ships (navigation Type I only): a second
#: reference, since the paper's table is better than those outputs for every method.
AUTHOR_OUTPUTS: dict[str, dict[str, float]] = {
    "navigation/goal": {"llirl": -17.5, "maml": -25.2, "ca": -35.3, "robust": -37.8,
                        "adaptive": -61.7},
}  # fmt: skip


def paper_method(method: str) -> str | None:
    """The paper's method a project method belongs to: ``llirl_trunk`` is a form of LLIRL."""
    if method in PAPER_METHODS:
        return method
    base = method.split("_", 1)[0]
    return base if base in PAPER_METHODS else None


def _table_for(env: str) -> PaperTable | None:
    return next((t for t in PAPER_TABLES if env in t.num_clusters), None)


def paper_return(method: str, env: str) -> float | None:
    """The published average return of ``method`` on ``env``, or ``None`` if there is none."""
    table, base = _table_for(env), paper_method(method)
    if table is None or base is None:
        return None
    return table.returns[base].get(env)


def paper_num_clusters(env: str) -> int | None:
    """LLIRL's published number of clusters on ``env``, or ``None``."""
    table = _table_for(env)
    return None if table is None else table.num_clusters[env]


def paper_table_name(env: str) -> str | None:
    """Which published table holds ``env`` (``"Table 2"``), or ``None``."""
    table = _table_for(env)
    return None if table is None else table.name


def method_sort_key(method: str) -> tuple[int, str]:
    """Orders methods as the paper's tables do, variants after their method."""
    base = paper_method(method)
    rank = METHOD_ORDER.index(base) if base is not None else len(METHOD_ORDER)
    return rank, method


def env_sort_key(env: str) -> tuple[int, str]:
    """Orders environments as the paper's columns do."""
    return (ENV_ORDER.index(env) if env in ENV_ORDER else len(ENV_ORDER)), env


def env_title(env: str) -> str:
    """The paper's name of ``env`` when it has one, else the project's."""
    return ENV_TITLES.get(env, env)
