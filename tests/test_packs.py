"""Checkpoints whose cost is what changed: the chunk packs of llirl.trainer.packs."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from llirl.errors import DamagedFileError
from llirl.storage import encode
from llirl.trainer import packs
from llirl.trainer.checkpoint import (
    checkpoint_paths,
    discard_checkpoints,
    find_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from llirl.trainer.packs import (
    MIN_CHUNK_BYTES,
    REF_KEY,
    PackWriter,
    pack_paths,
)

CLUSTERS, F = 12, 128  # a Gram row of 128 x 128 float64 is 128 KiB: one chunk a row


def library_state(clusters: int = CLUSTERS) -> dict:
    """A state shaped like LLIRL's: stacked per-cluster statistics and a list of policies."""
    g = torch.Generator().manual_seed(0)
    return {
        "progress": {"periods_done": 0, "returns": torch.zeros(3, dtype=torch.float64)},
        "gram": torch.randn(clusters, F, F, dtype=torch.float64, generator=g),
        "cross": torch.randn(clusters, F, 2, dtype=torch.float64, generator=g),
        "policies": [
            {"w": torch.randn(64, 64, generator=g), "b": torch.randn(64, generator=g)}
            for _ in range(clusters)
        ],
        "rng": (torch.randint(0, 255, (5056,), dtype=torch.uint8, generator=g), 3, 1.5),
    }


def same(a, b) -> bool:
    if isinstance(a, torch.Tensor):
        return (isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape
                and torch.equal(a, b))  # fmt: skip
    if isinstance(a, dict):
        return type(a) is type(b) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(same, a, b))
    return a == b


def pack_bytes(run_dir: Path) -> int:
    return sum(p.stat().st_size for p in pack_paths(run_dir))


def test_a_checkpoint_reads_back_every_tensor_exactly(tmp_path):
    base = torch.arange(24, dtype=torch.float32).reshape(4, 6)
    state = {
        **library_state(),
        "dtypes": [torch.ones(200, dtype=d) for d in (torch.bool, torch.int64, torch.float16,
                                                        torch.bfloat16, torch.complex64)],
        "views": {"transposed": base.t().repeat(4, 4), "slice": torch.randn(100, 9)[:, 3]},
        "small": torch.tensor(2.5),
        "empty": torch.zeros(0, 7),
    }  # fmt: skip
    save_checkpoint(tmp_path, state)
    back = read_checkpoint(tmp_path / "checkpoint.pt")
    assert back.pop("format") == 3
    assert same(back, state)
    stored = (tmp_path / "checkpoint.pt").stat().st_size
    assert stored < 20_000 < pack_bytes(tmp_path)  # the tensors are in the pack


def test_a_period_that_changes_one_cluster_writes_that_cluster(tmp_path):
    state, writer = library_state(), PackWriter(tmp_path)
    save_checkpoint(tmp_path, state, packs=writer)
    first = pack_bytes(tmp_path)
    state["gram"][5] += 1.0
    state["policies"][5]["w"] += 1.0
    state["progress"]["periods_done"] = 1
    save_checkpoint(tmp_path, state, packs=writer)
    added = pack_bytes(tmp_path) - first
    # one Gram row (128 KiB) and one policy weight (16 KiB); the untouched 11 are not rewritten,
    # nor the rows of the cross statistics' other groups
    assert added == F * F * 8 + 64 * 64 * 4
    assert same(read_checkpoint(tmp_path / "checkpoint.pt")["gram"], state["gram"])
    older = read_checkpoint(tmp_path / "checkpoint.1.pt")
    assert older["progress"]["periods_done"] == 0 and float(older["gram"][5, 0, 0]) == float(
        state["gram"][5, 0, 0] - 1.0
    )


def test_a_save_hashes_only_the_bytes_that_changed_and_names_chunks_as_hashing_would(tmp_path):
    """The digest memo: the second save of a state hashes only the Gram row and the policy a
    period changed (in place, or replaced by a new tensor of other bytes); every chunk's name
    is still its SHA-256 digest, as a writer without a memo gives."""
    (tmp_path / "memo").mkdir()
    (tmp_path / "plain").mkdir()
    state, writer = library_state(), PackWriter(tmp_path / "memo")
    save_checkpoint(tmp_path / "memo", state, packs=writer)
    total = writer.memo.hashed
    state["gram"][5] += 1.0  # in place
    state["policies"][7]["w"] = state["policies"][7]["w"] + 1.0  # replaced
    state["policies"].append({"w": torch.ones(64, 64), "b": torch.ones(64)})  # a new cluster
    before = writer.memo.hashed
    save_checkpoint(tmp_path / "memo", state, packs=writer)
    assert writer.memo.hashed - before == F * F * 8 + 2 * 64 * 64 * 4 + 64 * 4
    assert writer.memo.recognised == total - F * F * 8 - 64 * 64 * 4
    hashed = writer.memo.hashed
    memo_table = writer.split(state)[1]  # nothing changed: nothing hashed
    assert writer.memo.hashed == hashed
    plain_table = PackWriter(tmp_path / "plain").split(state)[1]  # a first save hashes all
    assert torch.equal(memo_table["digests"], plain_table["digests"])
    back = read_checkpoint(tmp_path / "memo" / "checkpoint.pt")
    assert same(back["gram"], state["gram"]) and same(back["policies"], state["policies"])


def test_a_long_run_writes_what_changes_and_keeps_the_disk_bounded(tmp_path, monkeypatch):
    """Packs close at SEGMENT_BYTES; the hot chunks move on, a closed pack mostly out of use is
    cleaned, and no save rewrites the library."""
    monkeypatch.setattr(packs, "SEGMENT_BYTES", 1 << 20)
    state, writer = library_state(), PackWriter(tmp_path)
    save_checkpoint(tmp_path, state, keep=2, packs=writer)
    live = pack_bytes(tmp_path)
    appended = []
    for period in range(1, 80):
        state["gram"][period % 3] += 1.0  # three hot clusters, nine never touched again
        state["policies"][period % 3]["w"] += 1.0
        state["progress"]["periods_done"] = period
        before = sum(writer.sizes.values())
        save_checkpoint(tmp_path, state, keep=2, packs=writer)
        appended.append(sum(writer.sizes.values()) - before)
        assert pack_bytes(tmp_path) <= 2 * live + 2 * packs.SEGMENT_BYTES
    changed = F * F * 8 + 64 * 64 * 4
    assert sorted(appended)[len(appended) // 2] == changed  # the median save: what changed
    assert max(appended) < live / 2  # a cleaning copies a few chunks, never the library
    assert len(pack_paths(tmp_path)) >= 2
    newest, older = (read_checkpoint(path) for path in checkpoint_paths(tmp_path))
    assert same(newest["gram"], state["gram"]) and same(newest["policies"], state["policies"])
    assert older["progress"]["periods_done"] == 78
    discard_checkpoints(tmp_path)
    assert pack_paths(tmp_path) == [] and checkpoint_paths(tmp_path) == []


def test_a_chunk_met_again_after_its_pack_was_cleaned_is_written_anew(tmp_path, monkeypatch):
    monkeypatch.setattr(packs, "SEGMENT_BYTES", 1)  # every save begins a new pack
    writer = PackWriter(tmp_path)
    a, b = {"w": torch.zeros(1000)}, {"w": torch.ones(1000)}
    for state in (a, b, b, b, a):  # a's pack is cleaned while b's are written; then a returns
        save_checkpoint(tmp_path, state, keep=1, packs=writer)
    assert same(read_checkpoint(tmp_path / "checkpoint.pt")["w"], a["w"])


def test_a_new_writer_begins_a_new_pack_and_leaves_the_old_one_to_the_ring(tmp_path):
    state = library_state()
    save_checkpoint(tmp_path, state, packs=PackWriter(tmp_path))
    save_checkpoint(tmp_path, state, packs=PackWriter(tmp_path))  # a resumed process
    assert [p.name for p in pack_paths(tmp_path)] == ["chunks.0.pack", "chunks.1.pack"]
    save_checkpoint(tmp_path, state, packs=PackWriter(tmp_path))  # chunks.0 is out of the ring
    assert [p.name for p in pack_paths(tmp_path)] == ["chunks.1.pack", "chunks.2.pack"]


def test_a_torn_pack_costs_the_newest_checkpoint_only(tmp_path):
    state, writer = library_state(), PackWriter(tmp_path)
    save_checkpoint(tmp_path, state, packs=writer)
    size = pack_bytes(tmp_path)
    state["gram"][0] += 1.0
    state["progress"]["periods_done"] = 1
    save_checkpoint(tmp_path, state, packs=writer)
    (pack,) = pack_paths(tmp_path)
    with open(pack, "r+b") as f:  # the new chunk's write was cut short
        f.truncate(size + 100)
    with pytest.raises(DamagedFileError, match=r"chunk of it in chunks\.0\.pack is torn"):
        read_checkpoint(tmp_path / "checkpoint.pt")
    found = find_checkpoint(tmp_path)
    assert found is not None and found.path.name == "checkpoint.1.pt"
    assert found.state["progress"]["periods_done"] == 0
    assert [p.name for p, _ in found.skipped] == ["checkpoint.pt"]


def test_an_altered_or_missing_pack_is_named(tmp_path):
    save_checkpoint(tmp_path, library_state())
    (pack,) = pack_paths(tmp_path)
    data = bytearray(pack.read_bytes())
    data[1000] ^= 1
    pack.write_bytes(bytes(data))
    with pytest.raises(DamagedFileError, match="torn or was altered") as refused:
        read_checkpoint(tmp_path / "checkpoint.pt")
    assert "checkpoint.pt" in str(refused.value)
    pack.unlink()
    with pytest.raises(DamagedFileError, match=r"chunks' file chunks\.0\.pack cannot be read"):
        read_checkpoint(tmp_path / "checkpoint.pt")


def test_a_checkpoint_of_the_previous_format_is_read_as_it_is(tmp_path):
    state = library_state()
    (tmp_path / "checkpoint.pt").write_bytes(encode({"format": 2, **state}))
    back = read_checkpoint(tmp_path / "checkpoint.pt")
    assert back.pop("format") == 2 and same(back, state)
    (tmp_path / "checkpoint.pt").write_bytes(encode({"format": 1, **state}))
    with pytest.raises(DamagedFileError, match="checkpoint format 1, this version reads 2 and 3"):
        read_checkpoint(tmp_path / "checkpoint.pt")


def test_small_tensors_stay_in_the_checkpoint_and_the_reserved_key_is_refused(tmp_path):
    small = torch.zeros(MIN_CHUNK_BYTES // 8 - 1, dtype=torch.float64)
    save_checkpoint(tmp_path, {"small": small})
    assert pack_paths(tmp_path) == []  # nothing to put in a pack
    assert same(read_checkpoint(tmp_path / "checkpoint.pt")["small"], small)
    with pytest.raises(ValueError, match=REF_KEY):
        save_checkpoint(tmp_path, {"x": {REF_KEY: 1}})
