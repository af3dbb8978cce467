"""Content-addressed blobs stored in the database, in chunks.

A blob is written in one transaction (its row and all its chunks appear together), one chunk
at a time so that memory stays bounded by the chunk size; identical content is stored once.
Reads are checked chunk by chunk against each chunk's sha256, and a whole read also against
the blob's sha256, so corrupt content is never served silently.
"""

from __future__ import annotations

import hashlib
import logging
import zlib
from collections.abc import Iterable, Iterator
from datetime import timedelta
from typing import Any, cast

import sqlalchemy as sa
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from skillbank.errors import ArtifactError, NotFoundError
from skillbank.registry.db import Database
from skillbank.registry.domain import BlobInfo, GcReport
from skillbank.registry.models import Base, BlobChunkRow, BlobRow, utcnow

logger = logging.getLogger(__name__)


def rechunk(chunks: Iterable[bytes], size: int) -> Iterator[bytes]:
    """Regroup a byte stream into pieces of exactly ``size`` bytes (the last may be shorter)."""
    buf = bytearray()
    for chunk in chunks:
        if not buf and len(chunk) == size:  # already the right size: no copy
            yield chunk
            continue
        buf += chunk
        while len(buf) >= size:
            yield bytes(buf[:size])
            del buf[:size]
    if buf:
        yield bytes(buf)


def _rowcount(result: sa.Result[Any]) -> int:
    # UPDATE results are cursor results; Session.execute is typed with the general Result
    return int(cast("sa.CursorResult[Any]", result).rowcount)


def insert_ignore(session: Session, model: type[Base], values: dict[str, object]) -> bool:
    """INSERT a row unless its key exists (no error, no lost update); True if inserted."""
    table = cast(sa.Table, model.__table__)
    dialect = session.get_bind().dialect.name
    if dialect == "postgresql":
        stmt: sa.Executable = (
            pg_insert(table).values(**values).on_conflict_do_nothing().returning(sa.literal(1))
        )
    elif dialect == "sqlite":
        stmt = (
            sqlite_insert(table).values(**values).on_conflict_do_nothing().returning(sa.literal(1))
        )
    else:  # pragma: no cover - only the two supported backends
        raise NotImplementedError(dialect)
    # rowcount is not reliable for INSERT here; RETURNING yields a row only when inserted
    return session.execute(stmt).first() is not None


class BlobStore:
    """Chunked blob storage on a :class:`Database`."""

    def __init__(self, db: Database, chunk_size: int) -> None:
        self.db = db
        self.chunk_size = chunk_size

    def exists(self, sha256: str) -> bool:
        """Whether the blob is stored."""
        with self.db.session() as s:
            return s.get(BlobRow, sha256) is not None

    def put(self, sha256: str, size: int, crc32: int, chunks: Iterable[bytes]) -> bool:
        """Store the bytes of ``chunks`` as blob ``sha256``; False if it was already stored.

        The content is re-hashed while it is written and the transaction rolled back unless
        it is exactly what ``sha256``, ``size`` and ``crc32`` say.
        """
        n_chunks = -(-size // self.chunk_size)
        with self.db.session(write=True) as s:
            now = utcnow()  # one stamp: touched_at == created_at until another put touches it
            row = {
                "sha256": sha256,
                "size": size,
                "crc32": crc32,
                "chunk_size": self.chunk_size,
                "n_chunks": n_chunks,
                "created_at": now,
                "touched_at": now,
            }
            while not insert_ignore(s, BlobRow, row):
                touch = (
                    sa.update(BlobRow).where(BlobRow.sha256 == sha256).values(touched_at=utcnow())
                )
                if _rowcount(s.execute(touch)) == 1:
                    return False
                # discarded since the insert saw it (PostgreSQL, read committed): insert it
            digest, crc, total, seq = hashlib.sha256(), 0, 0, 0
            for seq, piece in enumerate(rechunk(chunks, self.chunk_size)):
                digest.update(piece)
                crc = zlib.crc32(piece, crc)
                total += len(piece)
                s.execute(
                    sa.insert(BlobChunkRow).values(
                        blob_sha256=sha256,
                        seq=seq,
                        digest=hashlib.sha256(piece).hexdigest(),
                        data=piece,
                    )
                )
            if digest.hexdigest() != sha256 or total != size or crc != crc32:
                raise ArtifactError(
                    f"blob content does not match its digest (expected {sha256}, {size} bytes)"
                )
        logger.info("stored blob %s (%d bytes, %d chunks)", sha256, size, n_chunks)
        return True

    def discard_new(self, sha256s: Iterable[str]) -> int:
        """Delete those of ``sha256s`` that no other put has touched since they were stored
        and nothing refers to: the blobs of a registration that was then refused. How many.

        A put of the same content meanwhile touches the blob, which keeps it; a put after the
        delete stores it again (see :meth:`put`).
        """
        conditions = [BlobRow.sha256.in_(list(sha256s)), BlobRow.touched_at == BlobRow.created_at]
        conditions += self._unreferenced()
        with self.db.session(write=True) as s:
            doomed = s.execute(sa.select(BlobRow.sha256).where(*conditions)).scalars().all()
            for sha in doomed:
                s.execute(sa.delete(BlobChunkRow).where(BlobChunkRow.blob_sha256 == sha))
                s.execute(sa.delete(BlobRow).where(BlobRow.sha256 == sha))
        logger.info("discarded %d new blob(s) of a refused registration", len(doomed))
        return len(doomed)

    def info(self, sha256: str) -> BlobInfo:
        """Size, CRC and chunking of a stored blob."""
        with self.db.session() as s:
            blob = s.get(BlobRow, sha256)
            if blob is None:
                raise NotFoundError(f"no blob {sha256}")
            return BlobInfo(blob.sha256, blob.size, blob.crc32, blob.chunk_size, blob.n_chunks)

    def _fetch(self, s: Session, sha256: str, seq: int) -> tuple[bytes, str] | None:
        if self.db.dialect == "postgresql":
            # binary result format: the chunk arrives as its bytes, not as twice as much hex text
            raw: Any = s.connection().connection.driver_connection
            with raw.cursor(binary=True) as cur:
                cur.execute(
                    "SELECT data, digest FROM blob_chunks WHERE blob_sha256 = %s AND seq = %s",
                    (sha256, seq),
                )
                found = cur.fetchone()
        else:
            found = s.execute(
                sa.select(BlobChunkRow.data, BlobChunkRow.digest).where(
                    BlobChunkRow.blob_sha256 == sha256, BlobChunkRow.seq == seq
                )
            ).one_or_none()
        return None if found is None else (bytes(found[0]), str(found[1]))

    def _chunk(self, sha256: str, seq: int) -> tuple[bytes, str]:
        """A chunk's bytes, checked against its stored digest, and that digest."""
        with self.db.session() as s:
            row = self._fetch(s, sha256, seq)
        if row is None:
            raise ArtifactError(f"blob {sha256} is missing chunk {seq}")
        data, digest = row
        if hashlib.sha256(data).hexdigest() != digest:
            raise ArtifactError(f"blob {sha256} chunk {seq} is corrupt (sha256 mismatch)")
        return data, digest

    def iter_bytes(
        self, sha256: str, offset: int = 0, length: int | None = None
    ) -> Iterator[bytes]:
        """Bytes ``[offset, offset + length)`` of a blob, each chunk checked as it is read.

        A read of the whole blob is also checked against the blob's own sha256.
        """
        info = self.info(sha256)
        end = info.size if length is None else min(info.size, offset + length)
        if offset >= end:
            return
        whole = offset == 0 and end == info.size
        # a blob of one chunk is that chunk: its digest, checked as it is read, is the blob's
        whole_digest = None if info.n_chunks == 1 else hashlib.sha256()
        first, last = offset // info.chunk_size, (end - 1) // info.chunk_size
        for seq in range(first, last + 1):
            data, chunk_digest = self._chunk(sha256, seq)
            base = seq * info.chunk_size
            piece = data[max(offset - base, 0) : end - base]
            if whole and whole_digest is not None:
                whole_digest.update(data)
            elif whole and chunk_digest != sha256:
                raise ArtifactError(f"blob {sha256} is corrupt (sha256 mismatch)")
            yield piece
        if whole and whole_digest is not None and whole_digest.hexdigest() != sha256:
            raise ArtifactError(f"blob {sha256} is corrupt (sha256 mismatch)")

    def read(self, sha256: str) -> bytes:
        """A whole blob in memory (for small blobs such as manifests)."""
        return b"".join(self.iter_bytes(sha256))

    def _referencing(self) -> list[tuple[str, str]]:
        """(table, column) pairs that refer to blobs, from the database's own foreign keys.

        Reflection, rather than the models imported here, also keeps the blobs that tables
        added by later migrations refer to.
        """
        inspector = sa.inspect(self.db.engine)
        pairs: list[tuple[str, str]] = []
        for table in inspector.get_table_names():
            if table == BlobChunkRow.__tablename__:
                continue
            for fk in inspector.get_foreign_keys(table):
                if fk["referred_table"] == BlobRow.__tablename__:
                    pairs += [(table, c) for c in fk["constrained_columns"]]
        return pairs

    def _unreferenced(self) -> list[sa.ColumnElement[bool]]:
        """Conditions that no row of any table referring to blobs names the blob."""
        return [
            BlobRow.sha256.not_in(sa.select(sa.column(column)).select_from(sa.table(table)))
            for table, column in self._referencing()
        ]

    def gc(self, grace_seconds: float = 3600.0) -> GcReport:
        """Delete blobs nothing refers to and not touched in the last ``grace_seconds``."""
        cutoff = utcnow() - timedelta(seconds=grace_seconds)
        conditions = [BlobRow.touched_at < cutoff, *self._unreferenced()]
        with self.db.session(write=True) as s:
            rows = s.execute(sa.select(BlobRow.sha256, BlobRow.size).where(*conditions)).all()
            for sha, _ in rows:
                s.execute(sa.delete(BlobChunkRow).where(BlobChunkRow.blob_sha256 == sha))
                s.execute(sa.delete(BlobRow).where(BlobRow.sha256 == sha))
        removed = sum(size for _, size in rows)
        logger.info("gc removed %d blobs (%d bytes)", len(rows), removed)
        return GcReport(blobs_removed=len(rows), bytes_removed=removed)
