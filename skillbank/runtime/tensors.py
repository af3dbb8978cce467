"""A strict reader of the safetensors format, in numpy.

The format is an 8-byte little-endian header length, a JSON header mapping tensor names to
``{dtype, shape, data_offsets}`` and the raw little-endian bytes. The reader refuses anything
that is not exactly that: a header that does not parse or nests too deeply, unknown dtypes,
offsets outside the buffer or overlapping, sizes that do not match the shapes. Nothing is
ever unpickled.
"""

from __future__ import annotations

import itertools
import json
import math
import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.bounds import MAX_SAFETENSORS_HEADER, check_json_depth
from skillbank.errors import ArtifactError

_DTYPES: dict[str, str] = {
    "F64": "<f8",
    "F32": "<f4",
    "F16": "<f2",
    "I64": "<i8",
    "I32": "<i4",
    "I16": "<i2",
    "I8": "i1",
    "U8": "u1",
    "BOOL": "?",
}


def read_safetensors(data: bytes, what: str = "tensor file") -> dict[str, NDArray[Any]]:
    """Parse a safetensors buffer into read-only-free numpy arrays (copies)."""
    if len(data) < 8:
        raise ArtifactError(f"{what}: too short to be a safetensors file")
    (header_len,) = struct.unpack("<Q", data[:8])
    if header_len > min(len(data) - 8, MAX_SAFETENSORS_HEADER):
        raise ArtifactError(f"{what}: header length {header_len} exceeds the file")
    try:
        text = data[8 : 8 + header_len].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ArtifactError(f"{what}: the header is not valid JSON ({exc})") from None
    check_json_depth(text, f"{what}: the header")
    try:
        header = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"{what}: the header is not valid JSON ({exc})") from None
    if not isinstance(header, dict):
        raise ArtifactError(f"{what}: the header is not a JSON object")
    body = memoryview(data)[8 + header_len :]
    spans: list[tuple[int, int]] = []
    out: dict[str, NDArray[Any]] = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        array, span = _read_entry(name, entry, body, what)
        out[name] = array
        spans.append(span)
    spans.sort()
    for (_, end), (start, _) in itertools.pairwise(spans):
        if start < end:
            raise ArtifactError(f"{what}: tensors overlap")
    return out


def _read_entry(
    name: str, entry: Any, body: memoryview, what: str
) -> tuple[NDArray[Any], tuple[int, int]]:
    if not isinstance(entry, dict) or set(entry) != {"dtype", "shape", "data_offsets"}:
        raise ArtifactError(f"{what}: malformed entry for tensor {name!r}")
    dtype = _DTYPES.get(entry["dtype"]) if isinstance(entry["dtype"], str) else None
    shape, offsets = entry["shape"], entry["data_offsets"]
    if dtype is None:
        raise ArtifactError(f"{what}: tensor {name!r} has unsupported dtype {entry['dtype']!r}")
    if not (isinstance(shape, list) and all(isinstance(d, int) and d >= 0 for d in shape)):
        raise ArtifactError(f"{what}: tensor {name!r} has a malformed shape")
    if not (
        isinstance(offsets, list)
        and len(offsets) == 2
        and all(isinstance(o, int) for o in offsets)
        and 0 <= offsets[0] <= offsets[1] <= len(body)
    ):
        raise ArtifactError(f"{what}: tensor {name!r} has offsets outside the file")
    itemsize = np.dtype(dtype).itemsize
    if offsets[1] - offsets[0] != math.prod(shape) * itemsize:
        raise ArtifactError(f"{what}: tensor {name!r} size does not match its shape")
    raw = bytes(body[offsets[0] : offsets[1]])
    array = np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
    return array, (offsets[0], offsets[1])
