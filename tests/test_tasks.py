"""Task samplers and task files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from llirl.envs import BothTaskSampler, GoalTaskSampler, PuddleTaskSampler, load_tasks_file
from llirl.envs.tasks import PUDDLE_RADII
from llirl.errors import ConfigError


def _covers(centres: torch.Tensor, point: tuple[float, float]) -> torch.Tensor:
    dist = (centres.view(-1, 3, 2) - torch.tensor(point)).norm(dim=-1)
    return (dist <= torch.tensor(PUDDLE_RADII)).any(-1)


def test_goal_sampler_range_and_seed():
    g = GoalTaskSampler()
    a = g.sample(500, torch.Generator().manual_seed(3))
    b = g.sample(500, torch.Generator().manual_seed(3))
    assert a.shape == (500, 2) and torch.equal(a, b)
    assert a.min() >= -0.5 and a.max() <= 0.5
    assert a.std(0).min() > 0.25  # close to the uniform's 0.289


def test_puddles_never_cover_the_start():
    tasks = PuddleTaskSampler().sample(2000, torch.Generator().manual_seed(0))
    assert tasks.shape == (2000, 6)
    assert not _covers(tasks, (-0.5, -0.5)).any()
    assert tasks.min() >= -0.5 and tasks.max() <= 0.5


def test_both_sampler_layout():
    tasks = BothTaskSampler().sample(2000, torch.Generator().manual_seed(1))
    assert tasks.shape == (2000, 8)
    assert not _covers(tasks[:, :6], (0.0, 0.0)).any()
    # the start (0, 0) is a likely place for puddles, so rejection really happened
    raw = torch.rand(2000, 6, generator=torch.Generator().manual_seed(1)) - 0.5
    assert _covers(raw, (0.0, 0.0)).float().mean() > 0.05


def test_load_npy_and_csv(tmp_path):
    arr = np.array([[0.1, 0.2], [-0.3, 0.4], [0.0, 0.0]])
    np.save(tmp_path / "t.npy", arr)
    np.savetxt(tmp_path / "t.csv", arr, delimiter=",")
    for name in ("t.npy", "t.csv"):
        tasks = load_tasks_file(tmp_path / name, 2)
        assert tasks.shape == (3, 2)
        assert tasks.numpy() == pytest.approx(arr.astype(np.float32))


@pytest.mark.parametrize(
    ("content", "width", "match"),
    [
        (np.zeros((3, 3)), 2, r"shape \[T, 2\]"),
        (np.array([[0.1, np.nan]]), 2, "non-finite"),
        (np.zeros((0, 2)), 2, "T >= 1"),
    ],
)
def test_bad_task_files(tmp_path, content, width, match):
    np.save(tmp_path / "bad.npy", content)
    with pytest.raises(ConfigError, match=match) as info:
        load_tasks_file(tmp_path / "bad.npy", width)
    assert info.value.key == "schedule.tasks_file"


def test_missing_and_unknown_extension(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_tasks_file(tmp_path / "nope.npy", 2)
    (tmp_path / "t.txt").write_text("0.1,0.2\n")
    with pytest.raises(ConfigError, match=r"\.npy or \.csv"):
        load_tasks_file(tmp_path / "t.txt", 2)
