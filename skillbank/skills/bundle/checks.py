"""Streaming checks of bundle files against the manifest (size, sha256, safetensors header).

The safetensors header is read with a small strict parser of the documented format (8-byte
little-endian header length, JSON header, contiguous data); the tensor data itself is never
needed to check dtypes and shapes, so a 256 MiB replay buffer is verified in bounded memory.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
import zlib
from collections.abc import Iterable, Mapping
from typing import Any

from skillbank.bounds import MAX_SAFETENSORS_HEADER, check_json_depth
from skillbank.errors import ArtifactError
from skillbank.skills.bundle.manifest import METRICS_FILE, FileInfo, TensorInfo
from skillbank.skills.bundle.zipformat import BundleFile, BundleLimits

# safetensors dtype codes -> (numpy name, item size in bytes)
_ST_DTYPES: dict[str, tuple[str, int]] = {
    "BOOL": ("bool", 1),
    "U8": ("uint8", 1),
    "I8": ("int8", 1),
    "U16": ("uint16", 2),
    "I16": ("int16", 2),
    "F16": ("float16", 2),
    "U32": ("uint32", 4),
    "I32": ("int32", 4),
    "F32": ("float32", 4),
    "U64": ("uint64", 8),
    "I64": ("int64", 8),
    "F64": ("float64", 8),
}


def _safetensors_header(name: str, prefix: bytes, size: int) -> dict[str, TensorInfo] | None:
    """Tensors declared by a safetensors file, or None while ``prefix`` is too short."""
    if len(prefix) < 8:
        return None
    (n,) = struct.unpack("<Q", prefix[:8])
    if n > min(size - 8, MAX_SAFETENSORS_HEADER):
        raise ArtifactError(
            f"{name} is not a safetensors file (header length {n} does not fit in "
            f"{size} bytes; a pickle or other format renamed .safetensors?)",
            file=name,
        )
    if len(prefix) < 8 + n:
        return None
    try:
        text = prefix[8 : 8 + n].decode("utf-8")
    except UnicodeDecodeError:
        raise ArtifactError(f"{name} is not a safetensors file (header is not JSON)") from None
    check_json_depth(text, f"the safetensors header of {name}")
    try:
        header = json.loads(text)
    except ValueError:
        raise ArtifactError(f"{name} is not a safetensors file (header is not JSON)") from None
    if not isinstance(header, dict):
        raise ArtifactError(f"{name} is not a safetensors file (header is not an object)")
    return _tensor_table(name, header, size - 8 - int(n))


def _tensor_table(name: str, header: dict[str, Any], data_size: int) -> dict[str, TensorInfo]:
    tensors: dict[str, TensorInfo] = {}
    spans: list[tuple[int, int, str]] = []
    for key, entry in header.items():
        if key == "__metadata__":
            continue
        try:
            dtype, itemsize = _ST_DTYPES[entry["dtype"]]
            shape = tuple(int(s) for s in entry["shape"])
            begin, end = (int(v) for v in entry["data_offsets"])
        except (KeyError, TypeError, ValueError):
            raise ArtifactError(f"{name}: tensor {key!r} has a malformed header entry") from None
        if any(s < 0 for s in shape) or end - begin != math.prod(shape) * itemsize:
            raise ArtifactError(f"{name}: tensor {key!r} has data that does not fit its shape")
        tensors[key] = TensorInfo(dtype=dtype, shape=shape)
        spans.append((begin, end, key))
    cursor = 0
    for begin, end, key in sorted(spans):
        if begin != cursor:
            raise ArtifactError(f"{name}: tensor {key!r} overlaps or leaves a gap")
        cursor = end
    if cursor != data_size:
        raise ArtifactError(f"{name}: {data_size - cursor} bytes after the last tensor")
    return tensors


def compare_tensors(
    name: str, found: Mapping[str, TensorInfo], expected: Mapping[str, TensorInfo]
) -> None:
    """Refuse any difference between the tensors found and those the manifest declares."""
    missing = sorted(set(expected) - set(found))
    extra = sorted(set(found) - set(expected))
    if missing or extra:
        raise ArtifactError(
            f"{name}: tensors differ from the manifest (missing {missing}, undeclared {extra})",
            missing=missing,
            undeclared=extra,
        )
    for key, info in expected.items():
        got = found[key]
        if got.dtype != info.dtype or tuple(got.shape) != tuple(info.shape):
            raise ArtifactError(
                f"{name}: tensor {key!r} is {got.dtype}{list(got.shape)}, "
                f"the manifest says {info.dtype}{list(info.shape)}",
                tensor=key,
            )


class FileCheck:
    """Accumulates a file's bytes' digest and checks them against the manifest."""

    def __init__(
        self, name: str, info: FileInfo, limits: BundleLimits, known_sha256: str | None = None
    ) -> None:
        self.name = name
        self.info = info
        # bytes whose source has checked them against the manifest's very digest (a stored
        # blob of that sha256) need not be hashed again
        self._known = known_sha256 if known_sha256 == info.sha256 else None
        self._sha = hashlib.sha256() if self._known is None else None
        self._crc = 0
        self._size = 0
        self._prefix = bytearray()
        self._tensors: dict[str, TensorInfo] | None = None
        self._keep_all = name == METRICS_FILE
        self._limits = limits

    def update(self, chunk: bytes) -> None:
        """Feed the next bytes of the file."""
        self._size += len(chunk)
        if self._size > self.info.size:
            raise ArtifactError(
                f"{self.name} is larger than the {self.info.size} bytes the manifest declares"
            )
        if self._sha is not None:
            self._sha.update(chunk)
        self._crc = zlib.crc32(chunk, self._crc)
        if self._keep_all:
            if self._size > self._limits.max_json_bytes:
                raise ArtifactError(f"{self.name} exceeds {self._limits.max_json_bytes} bytes")
            self._prefix += chunk
        elif self.name.endswith(".safetensors") and self._tensors is None:
            self._prefix += chunk
            self._tensors = _safetensors_header(self.name, bytes(self._prefix), self.info.size)
            if self._tensors is not None:
                self._prefix = bytearray()

    def finish(self) -> BundleFile:
        """Check the whole file; return its digest record."""
        if self._size != self.info.size:
            raise ArtifactError(
                f"{self.name} has {self._size} bytes, the manifest declares {self.info.size} "
                "(truncated?)",
                file=self.name,
            )
        digest = self._sha.hexdigest() if self._sha is not None else str(self._known)
        if digest != self.info.sha256:
            raise ArtifactError(
                f"{self.name} is corrupt: sha256 {digest} differs from the manifest's "
                f"{self.info.sha256}",
                file=self.name,
            )
        if self.name.endswith(".safetensors"):
            if self._tensors is None:
                raise ArtifactError(f"{self.name} is not a safetensors file (too short)")
            compare_tensors(self.name, self._tensors, self.info.tensors)
        elif self.info.tensors:
            raise ArtifactError(f"{self.name} declares tensors but is not a safetensors file")
        return BundleFile(self.name, self._size, digest, self._crc)

    @property
    def content(self) -> bytes:
        """Whole content, kept only for JSON files."""
        return bytes(self._prefix)


def check_chunks(
    name: str,
    info: FileInfo,
    chunks: Iterable[bytes],
    limits: BundleLimits,
    known_sha256: str | None = None,
) -> tuple[BundleFile, bytes]:
    """Run :class:`FileCheck` over ``chunks``; also return the content of JSON files.

    ``known_sha256``: the digest the source guarantees of the bytes once all of them have been
    read without error (a content-addressed store checks what it serves); when it is the
    manifest's, the bytes are not hashed again.
    """
    check = FileCheck(name, info, limits, known_sha256)
    for chunk in chunks:
        check.update(chunk)
    return check.finish(), check.content
