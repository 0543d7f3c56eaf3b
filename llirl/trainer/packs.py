"""Chunk packs: a checkpoint's large tensors, written once and shared by the checkpoints after.

A lifelong run's state is mostly its library (LLIRL: each cluster's statistics and policy), and a
period changes a few clusters of it. Rewriting the whole state every period made the bytes a
period grow with the library (140 MB at 178 clusters). So a checkpoint keeps its small state in
its own verified file (:mod:`llirl.storage`) and moves every tensor of at least
:data:`MIN_CHUNK_BYTES` into *chunks*: the tensor's raw bytes (a large stacked tensor cut along
its first dimension into groups of about :data:`ROW_GROUP_BYTES`, so that a period touching one
cluster changes one group), each named by its SHA-256 digest. Chunks live in append-only
*packs* beside the checkpoints (``chunks.<n>.pack``); a save appends to the newest pack only the
chunks no pack of this writer holds yet, so its cost is what the period changed.

A pack is closed when it reaches :data:`SEGMENT_BYTES`, and the next save begins a new one. The
chunks that change often (the live policy, the clusters a period touches) are rewritten in the
newest pack, so an older pack's bytes go out of use while the chunks of clusters nobody visits
stay where they are. When less than :data:`CLEAN_BELOW` of a closed pack is still in use, a save
copies those chunks into the newest pack (a log-structured store's cleaning; amortised, a small
share of what a period changes), and the pack is deleted once no checkpoint of the ring refers
to it. A pack on disk is thus at most :data:`SEGMENT_BYTES` of which any part may be out of use,
or closed and at least :data:`CLEAN_BELOW` in use; no save ever rewrites the whole library.

What holds (docs/reliability.md): the pack is appended and flushed before the checkpoint that
refers to it is written, so a kill or a full disk in between leaves the older checkpoints whole
(their chunks lie before the new bytes); a chunk is read only after its digest matches (a torn
or altered chunk makes its checkpoints damaged, and the run falls back to an older one, as for
a damaged checkpoint file); and a chunk is raw bytes, read with ``torch.frombuffer``: nothing in
a pack is ever unpickled.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from llirl import rundir
from llirl.errors import DamagedFileError
from llirl.rundir import file_mode, sync_dir

#: Tensors at least this large (bytes) are stored as chunks; smaller ones stay in the checkpoint.
MIN_CHUNK_BYTES = 256
#: A tensor larger than this (bytes) is cut along its first dimension into chunks ...
SPLIT_BYTES = 64 << 10
#: ... of about this many bytes (whole rows; one row when a row is larger).
ROW_GROUP_BYTES = 64 << 10
#: A pack is closed at this size (bytes); the next save begins a new one.
SEGMENT_BYTES = 64 << 20
#: A closed pack of which less than this share is still in use is cleaned: its chunks in use are
#: copied into the newest pack. A cluster revisited at random moves its chunks to the newest pack,
#: so closed packs empty slowly; cleaning at a share u copies u / (1 - u) of the bytes it frees
#: (measured on 400 i.i.d. navigation periods: at 0.5 as many bytes copied as new ones written)
#: and leaves the disk at most 1 / u of what is in use.
CLEAN_BELOW = 0.25
#: The key of the dict that stands in for a tensor moved into chunks.
REF_KEY = "llirl.chunks"

_PACK_NAME = re.compile(r"chunks\.([0-9]+)\.pack")


def pack_name(number: int) -> str:
    """The file name of the run directory's ``number``-th pack."""
    return f"chunks.{number}.pack"


def pack_number(name: str) -> int | None:
    """The ``number`` of :func:`pack_name`, or ``None`` for a name that is not a pack's."""
    found = _PACK_NAME.fullmatch(name)
    return int(found.group(1)) if found else None


def pack_paths(run_dir: Path) -> list[Path]:
    """The packs in ``run_dir``, oldest first."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    numbered = [(pack_number(p.name), p) for p in run_dir.iterdir() if p.is_file()]
    return [p for n, p in sorted((n, p) for n, p in numbered if n is not None)]


def _dtype(name: str) -> torch.dtype:
    dtype = getattr(torch, name.removeprefix("torch."), None)
    if not isinstance(dtype, torch.dtype):
        raise ValueError(f"unknown dtype {name!r}")
    return dtype


def _pieces(tensor: torch.Tensor) -> Iterator[memoryview]:
    """The raw bytes of ``tensor`` (views, not copies): one piece, or row groups of about
    :data:`ROW_GROUP_BYTES` when it is larger than :data:`SPLIT_BYTES`."""
    flat = tensor.detach().cpu().contiguous().reshape(tensor.shape[0] if tensor.dim() else 1, -1)
    nbytes = flat.numel() * flat.element_size()
    step = flat.shape[0]
    if step >= 2 and nbytes > SPLIT_BYTES:
        step = max(1, ROW_GROUP_BYTES // (nbytes // flat.shape[0]))
    for start in range(0, flat.shape[0], step):
        yield flat[start : start + step].reshape(-1).view(torch.uint8).numpy().data


@dataclass
class Chunks:
    """The chunks one checkpoint refers to: their digests and where they lie (``packs[i]``)."""

    packs: list[str] = field(default_factory=list)
    pack_of: list[int] = field(default_factory=list)
    digests: list[bytes] = field(default_factory=list)
    offsets: list[int] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)

    def add(self, digest: bytes, pack: str, offset: int, length: int) -> None:
        if pack not in self.packs:
            self.packs.append(pack)
        self.pack_of.append(self.packs.index(pack))
        self.digests.append(digest)
        self.offsets.append(offset)
        self.lengths.append(length)

    def table(self) -> dict[str, Any]:
        """As stored in the checkpoint (the pack names and four tensors, however many chunks)."""
        count, raw = len(self.digests), bytearray(b"".join(self.digests))
        # frombuffer, not a list of ints: the table is made every period, thousands of rows
        digests = (
            torch.frombuffer(raw, dtype=torch.uint8) if raw else torch.zeros(0, dtype=torch.uint8)
        )
        return {
            "packs": list(self.packs),
            "pack_of": torch.tensor(self.pack_of, dtype=torch.int64),
            "digests": digests.reshape(count, 32),
            "offsets": torch.tensor(self.offsets, dtype=torch.int64),
            "lengths": torch.tensor(self.lengths, dtype=torch.int64),
        }


def sha256(path: str, piece: int, data: memoryview) -> bytes:
    """The chunk name of ``data``: its SHA-256 digest (``path`` and ``piece`` unused)."""
    return hashlib.sha256(data).digest()


#: ``digest(path, piece, data)``: the SHA-256 digest of ``data``, the ``piece``-th chunk of the
#: tensor at ``path`` in the state (which a memo may use to skip hashing bytes it has seen).
Digest = Callable[[str, int, memoryview], bytes]


def split_state(
    state: Any, place: Callable[[bytes, memoryview], int], digest: Digest = sha256, path: str = ""
) -> Any:
    """``state`` with every tensor of at least :data:`MIN_CHUNK_BYTES` replaced by a reference
    ``{REF_KEY: [chunk indices], "dtype": ..., "shape": [...]}``; ``place(digest, data)`` stores
    a chunk and returns its index."""
    if isinstance(state, torch.Tensor):
        if state.numel() * state.element_size() < MIN_CHUNK_BYTES:
            return state
        indices = [place(digest(path, i, data), data) for i, data in enumerate(_pieces(state))]
        return {REF_KEY: indices, "dtype": str(state.dtype), "shape": list(state.shape)}
    if isinstance(state, dict):
        if REF_KEY in state:
            raise ValueError(f"a checkpoint's state may not have a key {REF_KEY!r}")
        return type(state)(
            (k, split_state(v, place, digest, f"{path}/{k}")) for k, v in state.items()
        )
    if isinstance(state, list | tuple):
        return type(state)(
            split_state(v, place, digest, f"{path}/{i}") for i, v in enumerate(state)
        )
    return state


def _same_bytes(known: bytes, data: memoryview) -> bool:
    """Whether ``data`` holds exactly ``known``'s bytes (compared as 8-byte words where they
    divide: a memoryview's own comparison goes byte by byte, slower than hashing)."""
    if len(known) != len(data):
        return False
    word = np.uint64 if len(known) % 8 == 0 else np.uint8
    return bool((np.frombuffer(known, word) == np.frombuffer(data, word)).all())


class DigestMemo:
    """The digests of the last save's chunks, by where they lie in the state, with a copy of
    their bytes: a chunk whose bytes equal the copy's has its digest without hashing.

    A period changes a few clusters of the library, but every save used to hash all of it (at
    178 clusters, 146 MB: about 0.15 s a period, more than anything else that grows with the
    library). Comparing bytes is several times faster than SHA-256 and exact, so the digest is
    the one hashing would give: the memo changes nothing a checkpoint holds. Its cost is one
    copy of the state's chunks in memory.
    """

    def __init__(self) -> None:
        self._last: dict[tuple[str, int], tuple[bytes, bytes]] = {}
        self._now: dict[tuple[str, int], tuple[bytes, bytes]] = {}
        #: bytes hashed and bytes recognised, over this writer's saves
        self.hashed = self.recognised = 0

    def __call__(self, path: str, piece: int, data: memoryview) -> bytes:
        key = (path, piece)
        known = self._last.get(key)
        if known is not None and _same_bytes(known[0], data):
            self._now[key] = known
            self.recognised += len(data)
            return known[1]
        digest = hashlib.sha256(data).digest()
        self._now[key] = (bytes(data), digest)
        self.hashed += len(data)
        return digest

    def end_save(self) -> None:
        """Keeps what this save saw (a path no longer in the state is forgotten)."""
        self._last, self._now = self._now, {}


def join_state(state: Any, chunk: Callable[[int], bytes]) -> Any:
    """The inverse of :func:`split_state`: ``chunk(index)`` gives a chunk's verified bytes."""
    if isinstance(state, dict):
        if REF_KEY in state:
            data = bytearray(b"".join(chunk(int(i)) for i in state[REF_KEY]))  # never empty
            flat = torch.frombuffer(data, dtype=torch.uint8)
            return flat.view(_dtype(state["dtype"])).reshape(state["shape"])
        return type(state)((k, join_state(v, chunk)) for k, v in state.items())
    if isinstance(state, list | tuple):
        return type(state)(join_state(v, chunk) for v in state)
    return state


class PackWriter:
    """Writes the chunks of a run directory's checkpoints (one per run directory and process).

    It knows where the chunks it wrote lie; a new writer (a process that resumes) begins a new
    pack with everything, so that it never trusts bytes it did not write.
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        #: the pack appended to, and the size of each pack this writer wrote
        self.newest: Path | None = None
        self.sizes: dict[str, int] = {}
        #: digest -> (pack name, offset, length) of every chunk this writer holds on disk
        self.where: dict[bytes, tuple[str, int, int]] = {}
        #: the packs of each checkpoint this writer saved, newest first (the newest few)
        self.saved: list[list[str]] = []
        self.memo = DigestMemo()

    def split(self, state: Any) -> tuple[Any, dict[str, Any]]:
        """``(state with references, the chunk table)``, the chunks it needs on disk (flushed).

        Raises:
            OSError: a chunk could not be written (the pack is cut back to where it was).
        """
        order: list[bytes] = []
        index: dict[bytes, int] = {}
        data_of: dict[bytes, memoryview] = {}

        def place(digest: bytes, data: memoryview) -> int:
            if digest not in index:
                index[digest] = len(order)
                order.append(digest)
                data_of[digest] = data
            return index[digest]

        tree = split_state(state, place, self.memo)
        self.memo.end_save()
        if self.newest is None or self.sizes[self.newest.name] >= SEGMENT_BYTES:
            self._begin()
        assert self.newest is not None
        cleaned = self._to_clean(order)
        new = [d for d in order if d not in self.where or self.where[d][0] in cleaned]
        self._append([(d, data_of[d]) for d in new])
        if cleaned:  # forget them: a chunk met again later is written anew
            for name in cleaned:
                del self.sizes[name]
            self.where = {d: w for d, w in self.where.items() if w[0] not in cleaned}
        chunks = Chunks()
        for digest in order:
            chunks.add(digest, *self.where[digest])
        return tree, chunks.table()

    def _to_clean(self, order: list[bytes]) -> set[str]:
        """The closed packs less than :data:`CLEAN_BELOW` of which the state uses."""
        used = dict.fromkeys(self.sizes, 0)
        for digest in order:
            if digest in self.where:
                pack, _, length = self.where[digest]
                used[pack] += length
        newest = self.newest.name if self.newest is not None else None
        return {name for name, size in self.sizes.items()
                if name != newest and used[name] < CLEAN_BELOW * size}  # fmt: skip

    def _begin(self) -> None:
        existing = pack_paths(self.run_dir)
        number = (pack_number(existing[-1].name) or 0) + 1 if existing else 0
        self.newest = self.run_dir / pack_name(number)
        self.sizes[self.newest.name] = 0

    def _append(self, chunks: list[tuple[bytes, memoryview]]) -> None:
        assert self.newest is not None
        if not chunks:
            return
        pack = self.newest
        created = not pack.exists()
        fd = os.open(pack, os.O_WRONLY | os.O_CREAT | os.O_APPEND, file_mode(pack))
        try:
            start = os.lseek(fd, 0, os.SEEK_END)
            try:
                for _, data in chunks:
                    rundir._write_all(fd, data)
                os.fsync(fd)
            except BaseException:
                os.ftruncate(fd, start)  # a full disk: leave the pack as it was
                raise
        finally:
            os.close(fd)
        if created:
            sync_dir(self.run_dir)
        offset = start
        for digest, data in chunks:
            self.where[digest] = (pack.name, offset, len(data))
            offset += len(data)
        self.sizes[pack.name] = offset


def read_chunks(run_dir: Path, table: dict[str, Any], checkpoint: Path) -> Callable[[int], bytes]:
    """``chunk(index)``: the verified bytes of a chunk of ``table`` (a checkpoint's).

    Raises:
        DamagedFileError: the pack is missing or cannot be read, or a chunk's digest does not
            match (torn or altered); it names the checkpoint, and the pack.
    """
    names = [str(name) for name in table["packs"]]
    read: dict[int, bytes] = {}

    def data(pack: int) -> bytes:  # each pack read once, when a chunk of it is first asked for
        if pack not in read:
            try:
                read[pack] = (Path(run_dir) / names[pack]).read_bytes()
            except OSError as exc:
                raise DamagedFileError(
                    checkpoint, f"its chunks' file {names[pack]} cannot be read "
                    f"({exc.strerror or exc})"
                ) from None  # fmt: skip
        return read[pack]

    digests = table["digests"].contiguous().numpy().tobytes()
    pack_of, offsets = table["pack_of"].tolist(), table["offsets"].tolist()
    lengths = table["lengths"].tolist()

    def chunk(i: int) -> bytes:
        piece = data(pack_of[i])[offsets[i] : offsets[i] + lengths[i]]
        digest = digests[32 * i : 32 * i + 32]
        if len(piece) != lengths[i] or hashlib.sha256(piece).digest() != digest:
            raise DamagedFileError(
                checkpoint, f"a chunk of it in {names[pack_of[i]]} is torn or was altered (its "
                "digest does not match)"
            )  # fmt: skip
        return piece

    return chunk


__all__ = [
    "CLEAN_BELOW",
    "MIN_CHUNK_BYTES",
    "ROW_GROUP_BYTES",
    "SEGMENT_BYTES",
    "SPLIT_BYTES",
    "PackWriter",
    "join_state",
    "pack_name",
    "pack_number",
    "pack_paths",
    "read_chunks",
    "split_state",
]
