"""save_bundle, load_bundle and verify_bundle."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import safetensors.numpy

from skillbank.errors import ArtifactError
from skillbank.skills.bundle.checks import check_chunks, compare_tensors
from skillbank.skills.bundle.manifest import (
    ACTOR_FILE,
    BUNDLE_FILES,
    CRITIC_FILE,
    MANIFEST_FILE,
    METRICS_FILE,
    REPLAY_FILE,
    REPLAY_TENSORS,
    TENSOR_DTYPES,
    BundleManifest,
    FileInfo,
    TensorInfo,
    manifest_bytes,
    parse_json_object,
    parse_manifest,
)
from skillbank.skills.bundle.zipformat import (
    DEFAULT_LIMITS,
    BundleFile,
    BundleLimits,
    BundleSource,
    ZipSegment,
    canonical_order,
    canonical_zip_layout,
    iter_zip_range,
    open_source,
    zip_size,
)

Source = str | os.PathLike[str] | bytes | BinaryIO | BundleSource
Arrays = dict[str, np.ndarray]


@dataclass(frozen=True, eq=False)
class SkillBundle:
    """A skill in memory: its manifest and its tensors (``actor`` is None without an actor)."""

    manifest: BundleManifest
    critic: Arrays
    actor: Arrays | None
    replay: Arrays
    metrics: dict[str, Any] | None = None


@dataclass(frozen=True)
class VerifiedBundle:
    """A bundle checked in full without loading its tensors (what the registry ingests).

    ``files`` is in canonical zip order and includes ``manifest.json``; ``sha256`` and
    ``size`` are those of the canonical zip.
    """

    manifest: BundleManifest
    manifest_json: bytes
    files: tuple[BundleFile, ...]
    sha256: str
    size: int

    def layout(self) -> tuple[ZipSegment, ...]:
        """Segments of the canonical zip of this bundle."""
        return canonical_zip_layout(self.files)


def _read_manifest(source: BundleSource, limits: BundleLimits) -> tuple[BundleManifest, bytes]:
    if MANIFEST_FILE not in source.names():
        raise ArtifactError(
            f"bundle has no {MANIFEST_FILE} (missing file)", missing=[MANIFEST_FILE]
        )
    data = bytearray()
    for chunk in source.iter_chunks(MANIFEST_FILE):
        data += chunk
        if len(data) > limits.max_json_bytes:
            raise ArtifactError(f"{MANIFEST_FILE} exceeds {limits.max_json_bytes} bytes")
    return parse_manifest(bytes(data)), bytes(data)


def _check_file_set(manifest: BundleManifest, names: list[str]) -> None:
    present = set(names) - {MANIFEST_FILE}
    declared = set(manifest.files)
    unknown = sorted(present - set(BUNDLE_FILES))
    if unknown:
        raise ArtifactError(
            f"unexpected file(s) {unknown} in bundle; a bundle holds only "
            f"{[MANIFEST_FILE, *BUNDLE_FILES]}",
            unexpected=unknown,
        )
    missing = sorted(declared - present)
    if missing:
        raise ArtifactError(f"bundle is missing file(s) {missing}", missing=missing)
    undeclared = sorted(present - declared)
    if undeclared:
        raise ArtifactError(f"file(s) {undeclared} are not listed in the manifest")
    for required in (CRITIC_FILE, REPLAY_FILE):
        if required not in declared:
            raise ArtifactError(f"bundle is missing file {required!r}", missing=[required])
    if (ACTOR_FILE in declared) != (manifest.actor is not None):
        raise ArtifactError(
            f"manifest {'names' if manifest.actor else 'does not name'} an actor but "
            f"{ACTOR_FILE} is {'absent' if manifest.actor else 'present'}"
        )
    _check_replay(manifest.files[REPLAY_FILE].tensors)


def _check_replay(tensors: Mapping[str, TensorInfo]) -> None:
    missing = [k for k in REPLAY_TENSORS if k not in tensors]
    if missing:
        raise ArtifactError(f"{REPLAY_FILE} lacks tensor(s) {missing}", missing=missing)
    lengths = {k: (t.shape[0] if t.shape else None) for k, t in tensors.items()}
    if len(set(lengths.values())) != 1 or None in lengths.values():
        raise ArtifactError(
            f"{REPLAY_FILE}: tensors disagree on the number of transitions {lengths}"
        )


def _skip(chunks: Iterator[bytes], offset: int, length: int) -> Iterator[bytes]:
    """Bytes ``[offset, offset + length)`` of a chunk stream."""
    pos = 0
    for chunk in chunks:
        lo, hi = max(offset - pos, 0), min(offset + length - pos, len(chunk))
        if lo < hi:
            yield chunk[lo:hi]
        pos += len(chunk)
        if pos >= offset + length:
            return


def verify_bundle(source: Source, limits: BundleLimits = DEFAULT_LIMITS) -> VerifiedBundle:
    """Check a bundle completely, streaming (bounded memory), without loading tensors.

    Every check of :func:`load_bundle` is made: schema, file set, sizes, sha256, safetensors
    headers against the manifest's dtypes and shapes. Returns the digests for ingestion.
    """
    src = open_source(source, limits)
    try:
        manifest, raw = _read_manifest(src, limits)
        _check_file_set(manifest, src.names())
        files = [BundleFile(MANIFEST_FILE, len(raw), hashlib.sha256(raw).hexdigest(), _crc(raw))]
        for name in sorted(manifest.files):
            files.append(check_chunks(name, manifest.files[name], src.iter_chunks(name), limits)[0])
        ordered = tuple(canonical_order(files, MANIFEST_FILE))
        layout = canonical_zip_layout(ordered)
        digest = hashlib.sha256()
        for piece in iter_zip_range(layout, lambda n, o, ln: _skip(src.iter_chunks(n), o, ln)):
            digest.update(piece)
        return VerifiedBundle(manifest, raw, ordered, digest.hexdigest(), zip_size(layout))
    finally:
        src.close()


def _crc(data: bytes) -> int:
    return zlib.crc32(data)


def _load_tensors(name: str, data: bytes, info: FileInfo) -> Arrays:
    try:
        arrays = safetensors.numpy.load(data)
    except Exception as exc:  # SafetensorError derives from Exception only
        raise ArtifactError(f"{name} is not a valid safetensors file: {exc}") from None
    found = {k: TensorInfo(dtype=v.dtype.name, shape=tuple(v.shape)) for k, v in arrays.items()}
    compare_tensors(name, found, info.tensors)
    return arrays


def load_bundle(
    source: Source,
    limits: BundleLimits = DEFAULT_LIMITS,
    *,
    replay_data: bool = True,
    check_replay: bool = True,
) -> SkillBundle:
    """Load a bundle (directory, zip path, zip bytes, file object or an open
    :class:`~skillbank.skills.bundle.zipformat.BundleSource`), verifying everything.

    Refuses with :class:`ArtifactError`: unknown schema versions, missing/extra/undeclared
    files, size or sha256 mismatches, tensors whose dtype or shape differs from the manifest,
    anything that is not safetensors, unsafe zip entries and zip bombs.

    With ``replay_data=False`` ``replay.safetensors`` is checked as completely (size, sha256,
    header against the manifest) but streamed rather than read into memory, and its arrays
    are read-only views of the declared dtypes and shapes holding zeros: what checking that
    the rest of the system can read a large bundle needs, in bounded memory. With
    ``check_replay=False`` as well, ``replay.safetensors`` is not read at all (its arrays are
    the same zero views): for a reader that never uses it, of a bundle admitted before. Kept
    replay data (``replay_data=True``) is always read and checked.
    """

    src = open_source(source, limits)
    known = getattr(src, "known_sha256", None)  # a source that checks what it serves
    try:
        manifest, _ = _read_manifest(src, limits)
        _check_file_set(manifest, src.names())
        contents: dict[str, bytes] = {}
        for name in sorted(manifest.files):
            digest = known(name) if callable(known) else None
            if name == REPLAY_FILE and not replay_data:
                if check_replay:
                    chunks = src.iter_chunks(name)
                    check_chunks(name, manifest.files[name], chunks, limits, digest)
                continue
            data = b"".join(src.iter_chunks(name))
            check_chunks(name, manifest.files[name], [data], limits, digest)
            contents[name] = data
    finally:
        src.close()
    tensors = {
        name: _load_tensors(name, data, manifest.files[name])
        for name, data in contents.items()
        if name.endswith(".safetensors")
    }
    if not replay_data:
        tensors[REPLAY_FILE] = {
            key: np.broadcast_to(np.zeros((), dtype=info.dtype), info.shape)
            for key, info in manifest.files[REPLAY_FILE].tensors.items()
        }
    metrics = None
    if METRICS_FILE in contents:
        metrics = parse_json_object(contents[METRICS_FILE], METRICS_FILE)
    return SkillBundle(
        manifest=manifest,
        critic=tensors[CRITIC_FILE],
        actor=tensors.get(ACTOR_FILE),
        replay=tensors[REPLAY_FILE],
        metrics=metrics,
    )


def _tensor_bytes(
    what: str, arrays: Mapping[str, np.ndarray]
) -> tuple[bytes, dict[str, TensorInfo]]:
    prepared: dict[str, np.ndarray] = {}
    infos: dict[str, TensorInfo] = {}
    for key, value in arrays.items():
        array = np.ascontiguousarray(value)
        if array.dtype.name not in TENSOR_DTYPES or key == "__metadata__":
            raise ArtifactError(f"{what} tensor {key!r} has unsupported dtype {array.dtype}")
        prepared[key] = array
        infos[key] = TensorInfo(dtype=array.dtype.name, shape=array.shape)
    return safetensors.numpy.save(prepared), infos


def _serialise(bundle: SkillBundle) -> dict[str, tuple[bytes, dict[str, TensorInfo]]]:
    if (bundle.actor is None) != (bundle.manifest.actor is None):
        raise ArtifactError("actor tensors must be given exactly when the manifest names an actor")
    _check_replay(
        {k: TensorInfo(dtype="float32", shape=np.shape(v)) for k, v in bundle.replay.items()}
    )
    out = {
        CRITIC_FILE: _tensor_bytes("critic", bundle.critic),
        REPLAY_FILE: _tensor_bytes("replay", bundle.replay),
    }
    if bundle.actor is not None:
        out[ACTOR_FILE] = _tensor_bytes("actor", bundle.actor)
    if bundle.metrics is not None:
        try:
            text = json.dumps(bundle.metrics, sort_keys=True, indent=2, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ArtifactError(f"metrics are not JSON-safe: {exc}") from None
        out[METRICS_FILE] = (text.encode("utf-8") + b"\n", {})
    return out


def save_bundle(bundle: SkillBundle, path: str | os.PathLike[str]) -> str:
    """Write ``bundle`` to ``path`` (a ``.zip`` file, or else a directory).

    The manifest's ``files`` are recomputed from the tensors. Returns the sha256 of the
    bundle's canonical zip, the same whichever form is written.
    """
    contents = _serialise(bundle)
    infos = {
        name: FileInfo(sha256=hashlib.sha256(data).hexdigest(), size=len(data), tensors=tensors)
        for name, (data, tensors) in contents.items()
    }
    manifest = bundle.manifest.model_copy(update={"files": infos})
    blobs = {name: data for name, (data, _) in contents.items()}
    blobs[MANIFEST_FILE] = manifest_bytes(manifest)
    members = canonical_order(
        [BundleFile(n, len(d), hashlib.sha256(d).hexdigest(), _crc(d)) for n, d in blobs.items()],
        MANIFEST_FILE,
    )
    layout = canonical_zip_layout(members)

    def read(name: str, offset: int, length: int) -> Iterator[bytes]:
        yield blobs[name][offset : offset + length]

    target = Path(path)
    digest = hashlib.sha256()
    if target.suffix.lower() == ".zip":
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".bundle-", suffix=".zip")
        try:
            with os.fdopen(fd, "wb") as out:
                for piece in iter_zip_range(layout, read):
                    digest.update(piece)
                    out.write(piece)
            os.replace(tmp, target)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return digest.hexdigest()
    _write_directory(target, blobs)
    for piece in iter_zip_range(layout, read):
        digest.update(piece)
    return digest.hexdigest()


def _write_directory(target: Path, blobs: Mapping[str, bytes]) -> None:
    target.mkdir(parents=True, exist_ok=True)
    foreign = sorted(
        p.name for p in target.iterdir() if p.name not in (MANIFEST_FILE, *BUNDLE_FILES)
    )
    if foreign:
        raise ArtifactError(
            f"{target} holds other files {foreign}; refusing to write a bundle there"
        )
    for stale in (ACTOR_FILE, METRICS_FILE):
        if stale not in blobs:
            (target / stale).unlink(missing_ok=True)
    for name, data in blobs.items():
        (target / name).write_bytes(data)


__all__ = ["SkillBundle", "VerifiedBundle", "load_bundle", "save_bundle", "verify_bundle"]
