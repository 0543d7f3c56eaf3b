"""Files a run reads back (checkpoints, the pre-training cache): verified, and never code.

A stored file is one header line, ``llirl-verified 1 sha256=<hex digest of the rest>``, and a
``torch.save`` payload. Reading it checks the header and the checksum first, so a torn file (a
write cut short by a kill or a full disk) or one altered on disk is recognised as such rather
than failing somewhere inside ``torch.load``; then the payload is read with
``torch.load(..., weights_only=True)``, which builds tensors and plain Python values only and
refuses any pickle that asks to import or call something. The checksum is no signature (whoever
can write the file can compute it); what keeps a planted file from running code is
``weights_only``. Every failure is a :class:`~llirl.errors.DamagedFileError` naming the file.

So that every file written can be read that way, :func:`encode` refuses values other than
tensors, numbers, strings, ``None`` and lists, tuples and dicts of them; the states that had
NumPy arrays or RNG tuples in them convert those on save (see
:mod:`llirl.trainer.checkpoint`).
"""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import re
from collections import OrderedDict
from pathlib import Path
from typing import Any

import torch

from llirl.errors import DamagedFileError, UnsafeFileError

#: The start of a stored file's header line; the hex digest and a newline follow.
MAGIC = b"llirl-verified 1 sha256="
_DIGEST_LEN = 64
_LEAVES = (str, bytes, int, float, complex, bool, type(None), torch.Tensor, torch.Size,
           torch.dtype, torch.device)  # fmt: skip
_CONTAINERS = (dict, OrderedDict, list, tuple)


#: Leaf types met by the thousand in a run's state (a record's numbers, a tensor): passed over
#: without a call or an entry's name, which a checkpoint of a long run would otherwise pay for
#: each of its tens of thousands of entries every period.
_COMMON_LEAVES = frozenset({str, int, float, bool, type(None), torch.Tensor})


def check_plain(value: Any, where: str = "state") -> None:
    """Refuses (``TypeError``, naming the entry) a value that ``weights_only`` could not read:
    a file written with it would be refused when the run comes back to it."""
    if isinstance(value, _LEAVES):
        return
    if type(value) not in _CONTAINERS:
        raise TypeError(
            f"{where} is a {type(value).__module__}.{type(value).__qualname__}: a stored file "
            "holds tensors and plain Python values only (numbers, strings, None, lists, "
            "tuples, dicts), so that reading it never runs code"
        )
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str | int):
                raise TypeError(f"{where} has a key of type {type(key).__name__}")
            if type(item) not in _COMMON_LEAVES:
                check_plain(item, f"{where}.{key}")
    else:
        for i, item in enumerate(value):
            if type(item) not in _COMMON_LEAVES:
                check_plain(item, f"{where}[{i}]")


def seal(payload: bytes) -> bytes:
    """``payload`` behind its header line (the checksum of the payload)."""
    return MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload


def encode(value: Any) -> bytes:
    """The bytes of a stored file holding ``value`` (checked with :func:`check_plain`)."""
    check_plain(value)
    buf = io.BytesIO()
    torch.save(value, buf)
    return seal(buf.getvalue())


def unseal(data: bytes, path: Path | str) -> bytes:
    """The payload of a stored file's bytes, once its header and checksum hold.

    Raises:
        DamagedFileError: empty, not a stored file, or the checksum does not match.
    """
    if not data:
        raise DamagedFileError(path, "empty (a write that was cut short)")
    if not data.startswith(MAGIC):
        if data.startswith(b"PK\x03\x04"):
            raise DamagedFileError(
                path, "a torch file without this version's header and checksum (written by an "
                "earlier llirl, or put there by hand); it is not read"
            )  # fmt: skip
        raise DamagedFileError(path, "not a file this program wrote (no llirl header); not read")
    start = len(MAGIC) + _DIGEST_LEN + 1
    if len(data) < start or data[start - 1 : start] != b"\n":
        raise DamagedFileError(path, "its header is cut short (a write that was cut short)")
    digest, payload = data[len(MAGIC) : start - 1], data[start:]
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise DamagedFileError(
            path, "its checksum does not match: the file is torn (a write cut short) or was altered"
        )
    return payload


def decode(data: bytes, path: Path | str, map_location: Any = "cpu") -> Any:
    """The value a stored file's bytes hold (:func:`unseal`, then ``weights_only`` loading).

    Raises:
        UnsafeFileError: the payload asks to import or call code; nothing of it ran.
        DamagedFileError: any other reason it cannot be read.
    """
    payload = unseal(data, path)
    try:
        return torch.load(io.BytesIO(payload), map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        if "Weights only load failed" not in text:
            raise DamagedFileError(path, f"unreadable ({text.splitlines()[0]})") from None
        found = re.search(r"GLOBAL ([\w.]+)", text)
        what = f"it imports {found.group(1)}" if found else "it holds more than plain data"
        raise UnsafeFileError(
            path, f"refused: it asks to run code ({what}), which no file this program writes "
            "does, so it was planted or altered; nothing in it was run"
        ) from None  # fmt: skip
    except Exception as exc:  # a payload that passed the checksum yet is no torch file
        raise DamagedFileError(path, f"unreadable ({type(exc).__name__}: {exc})") from None


def json_tensor(value: Any) -> torch.Tensor:
    """``value`` as the UTF-8 bytes of its JSON text in a ``uint8`` tensor (NaN and the
    infinities kept, floats exactly): how a run stores a record of plain values (a period's
    inference record) in its checkpoints, so that the record is one chunk of the pack, written
    once (:mod:`llirl.trainer.packs`), not pickled again with every checkpoint. ``value``
    holds dicts with string keys, lists, strings, numbers, booleans and ``None`` (a tuple would
    come back a list)."""
    text = json.dumps(value, allow_nan=True, separators=(",", ":"))
    return torch.frombuffer(bytearray(text.encode()), dtype=torch.uint8)


def from_json_tensor(tensor: torch.Tensor) -> Any:
    """The value :func:`json_tensor` stored."""
    return json.loads(tensor.numpy().tobytes().decode())


def read_verified(path: Path, map_location: Any = "cpu") -> Any:
    """The value stored in ``path`` (see :func:`decode`).

    Raises:
        DamagedFileError: the file cannot be read, or is not whole (``UnsafeFileError``: it
            would run code).
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise DamagedFileError(path, f"cannot be read ({exc.strerror or exc})") from None
    return decode(data, path, map_location)


__all__ = [
    "MAGIC",
    "check_plain",
    "decode",
    "encode",
    "from_json_tensor",
    "json_tensor",
    "read_verified",
    "seal",
    "unseal",
]
