"""Blob store: chunked round trips, dedupe, verified reads, ranges, gc."""

from __future__ import annotations

import hashlib
import os
import zlib
from typing import Any

import pytest
import sqlalchemy as sa

from skillbank.errors import ArtifactError
from skillbank.registry.models import BlobChunkRow, BlobRow


def _put(registry: Any, data: bytes, pieces: int = 7) -> str:
    sha = hashlib.sha256(data).hexdigest()
    step = max(len(data) // pieces, 1)
    chunks = [data[i : i + step] for i in range(0, len(data), step)]
    registry.blobs.put(sha, len(data), zlib.crc32(data), chunks)
    return sha


def test_round_trip_over_several_chunks(registry: Any) -> None:
    data = os.urandom(64 * 1024 * 3 + 123)
    sha = _put(registry, data)
    info = registry.blobs.info(sha)
    assert (info.size, info.n_chunks) == (len(data), 4)
    assert registry.blobs.read(sha) == data


@pytest.mark.parametrize(("offset", "length"), [(0, 10), (65530, 20), (100_000, 200_000), (5, 0)])
def test_range_reads(registry: Any, offset: int, length: int) -> None:
    data = os.urandom(64 * 1024 * 3 + 123)
    sha = _put(registry, data)
    got = b"".join(registry.blobs.iter_bytes(sha, offset, length))
    assert got == data[offset : offset + length]


def test_identical_content_is_stored_once(registry: Any) -> None:
    data = os.urandom(1000)
    sha = _put(registry, data)
    assert registry.blobs.put(sha, len(data), zlib.crc32(data), [data]) is False
    with registry.session() as s:
        assert s.execute(sa.select(sa.func.count()).select_from(BlobRow)).scalar_one() == 1
        assert s.execute(sa.select(sa.func.count()).select_from(BlobChunkRow)).scalar_one() == 1


def test_content_not_matching_its_digest_is_not_stored(registry: Any) -> None:
    data = os.urandom(1000)
    sha = hashlib.sha256(b"something else").hexdigest()
    with pytest.raises(ArtifactError, match="does not match its digest"):
        registry.blobs.put(sha, len(data), zlib.crc32(data), [data])
    assert not registry.blobs.exists(sha)
    with registry.session() as s:
        assert s.execute(sa.select(sa.func.count()).select_from(BlobChunkRow)).scalar_one() == 0


def test_corrupt_chunk_is_detected_on_read(registry: Any) -> None:
    data = os.urandom(64 * 1024 * 2)
    sha = _put(registry, data)
    with registry.session(write=True) as s:
        s.execute(
            sa.update(BlobChunkRow)
            .where(BlobChunkRow.blob_sha256 == sha, BlobChunkRow.seq == 1)
            .values(data=b"\0" * (64 * 1024))
        )
    with pytest.raises(ArtifactError, match="chunk 1 is corrupt"):
        registry.blobs.read(sha)
    # a range inside the intact chunk is still served
    assert b"".join(registry.blobs.iter_bytes(sha, 0, 100)) == data[:100]


def test_a_one_chunk_blob_replaced_with_its_digest_is_detected_on_read(registry: Any) -> None:
    data = os.urandom(1000)
    sha = _put(registry, data, pieces=1)
    forged = os.urandom(1000)
    with registry.session(write=True) as s:  # the chunk and its digest agree, not the blob
        s.execute(
            sa.update(BlobChunkRow)
            .where(BlobChunkRow.blob_sha256 == sha)
            .values(data=forged, digest=hashlib.sha256(forged).hexdigest())
        )
    assert registry.blobs.info(sha).n_chunks == 1
    with pytest.raises(ArtifactError, match="sha256 mismatch"):
        registry.blobs.read(sha)


def test_gc_removes_only_unreachable_old_blobs(
    registry: Any, bundle_factory: Any, tmp_path: Any
) -> None:
    from skillbank.skills.bundle import save_bundle

    save_bundle(bundle_factory(), tmp_path / "b.zip")
    version = registry.register_bundle(tmp_path / "b.zip")
    orphan = _put(registry, os.urandom(5000))
    assert registry.gc(grace_seconds=3600).blobs_removed == 0  # too recent: an upload in flight
    report = registry.gc(grace_seconds=0)
    assert (report.blobs_removed, report.bytes_removed) == (1, 5000)
    assert not registry.blobs.exists(orphan)
    for artifact in version.artifacts:
        assert registry.blobs.exists(artifact.sha256)
