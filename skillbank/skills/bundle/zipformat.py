"""The canonical bundle zip (deterministic bytes) and the guarded readers of bundle sources.

The canonical zip stores every member uncompressed, with CRC and sizes in the local headers,
a fixed timestamp (1980-01-01) and fixed attributes, ``manifest.json`` first and the rest
sorted by name. Its layout is a pure function of ``(name, size, crc32)`` per member, which lets
the registry serve byte ranges of a zip it never materialises.

Readers (:func:`open_source`) accept a directory, a zip path, zip bytes or a binary file
object, and refuse symlinks (in a zip: entries whose Unix mode, in the external attributes,
is a link or any other non-regular file), sub-directories, absolute or ``..`` names, encrypted
entries, unknown compression methods, and entries whose size or compression ratio exceed the
limits.
"""

from __future__ import annotations

import io
import os
import stat
import struct
import zipfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import BinaryIO, Protocol, cast

from skillbank.errors import ArtifactError
from skillbank.zipentry import check_regular_entry

GiB = 1024**3
MiB = 1024**2
_ZIP32_LIMIT = 0xFFFFFFFF
_DOS_DATE = (0 << 9) | (1 << 5) | 1  # 1980-01-01, the earliest date a zip can hold
_DOS_TIME = 0
_EXTERNAL_ATTR = (stat.S_IFREG | 0o644) << 16
_VERSION = 20
_MADE_BY = (3 << 8) | _VERSION  # "made by" Unix, zip spec 2.0


@dataclass(frozen=True)
class BundleLimits:
    """Bounds applied to anything read as a bundle (zip bomb and resource guards)."""

    max_total_bytes: int = _ZIP32_LIMIT
    max_entries: int = 32
    max_ratio: float = 200.0
    #: entries smaller than this are exempt from the ratio check (tiny JSON compresses well)
    ratio_min_bytes: int = 1 * MiB
    max_json_bytes: int = 16 * MiB


DEFAULT_LIMITS = BundleLimits()


@dataclass(frozen=True)
class BundleFile:
    """One member of a bundle: its name, size, sha256 and CRC-32."""

    name: str
    size: int
    sha256: str
    crc32: int


@dataclass(frozen=True)
class ZipSegment:
    """A contiguous piece of the canonical zip: literal ``data``, or bytes of ``member``."""

    offset: int
    length: int
    data: bytes = b""
    member: str | None = None


def _local_header(member: BundleFile) -> bytes:
    name = member.name.encode("ascii")
    return (
        struct.pack(
            "<IHHHHHIIIHH",
            0x04034B50,
            _VERSION,
            0,
            zipfile.ZIP_STORED,
            _DOS_TIME,
            _DOS_DATE,
            member.crc32,
            member.size,
            member.size,
            len(name),
            0,
        )
        + name
    )


def _central_entry(member: BundleFile, offset: int) -> bytes:
    name = member.name.encode("ascii")
    return (
        struct.pack(
            "<IHHHHHHIIIHHHHHII",
            0x02014B50,
            _MADE_BY,
            _VERSION,
            0,
            zipfile.ZIP_STORED,
            _DOS_TIME,
            _DOS_DATE,
            member.crc32,
            member.size,
            member.size,
            len(name),
            0,
            0,
            0,
            0,
            _EXTERNAL_ATTR,
            offset,
        )
        + name
    )


def canonical_order(members: Sequence[BundleFile], first: str) -> list[BundleFile]:
    """``first`` (the manifest) then the others sorted by name."""
    return sorted(members, key=lambda m: (m.name != first, m.name))


def canonical_zip_layout(members: Sequence[BundleFile]) -> tuple[ZipSegment, ...]:
    """Segments of the canonical zip of ``members`` (already in canonical order).

    The zip is: for each member, local header + data; then the central directory and the
    end-of-central-directory record. Offsets are exact, so ``sum(lengths)`` is the zip size.
    """
    segments: list[ZipSegment] = []
    central = bytearray()
    offset = 0
    for member in members:
        header = _local_header(member)
        central += _central_entry(member, offset)
        segments.append(ZipSegment(offset, len(header), data=header))
        offset += len(header)
        segments.append(ZipSegment(offset, member.size, member=member.name))
        offset += member.size
    end = struct.pack(
        "<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(central), offset, 0
    )
    if offset + len(central) + len(end) > _ZIP32_LIMIT:
        raise ArtifactError("bundle too large: the canonical zip is limited to 4 GiB")
    segments.append(ZipSegment(offset, len(central) + len(end), data=bytes(central) + end))
    return tuple(segments)


def zip_size(segments: Sequence[ZipSegment]) -> int:
    """Total size in bytes of a layout."""
    return segments[-1].offset + segments[-1].length if segments else 0


ReadMember = Callable[[str, int, int], Iterator[bytes]]


def iter_zip_range(
    segments: Sequence[ZipSegment], read_member: ReadMember, start: int = 0, stop: int | None = None
) -> Iterator[bytes]:
    """Bytes ``[start, stop)`` of a laid-out zip; ``read_member(name, offset, length)``."""
    stop = zip_size(segments) if stop is None else stop
    for seg in segments:
        lo, hi = max(start, seg.offset), min(stop, seg.offset + seg.length)
        if lo >= hi:
            continue
        if seg.member is None:
            yield seg.data[lo - seg.offset : hi - seg.offset]
        else:
            yield from read_member(seg.member, lo - seg.offset, hi - lo)


class BundleSource(Protocol):
    """A readable bundle: names of its files and a way to stream each."""

    def names(self) -> list[str]:
        """The bundle's file names, sorted (no directories)."""
        ...

    def iter_chunks(self, name: str, chunk_size: int = ...) -> Iterator[bytes]:
        """The bytes of file ``name`` in chunks of at most ``chunk_size``."""
        ...

    def close(self) -> None:
        """Release what the source holds open."""
        ...


class DirSource:
    """A bundle directory: plain regular files only, no links, no sub-directories."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._names: list[str] = []
        for entry in sorted(os.scandir(root), key=lambda e: e.name):
            if entry.is_symlink():
                raise ArtifactError(f"bundle entry {entry.name!r} is a symbolic link; refused")
            if not entry.is_file(follow_symlinks=False):
                raise ArtifactError(f"bundle entry {entry.name!r} is not a regular file")
            self._names.append(entry.name)

    def names(self) -> list[str]:
        """The directory's file names, sorted."""
        return list(self._names)

    def iter_chunks(self, name: str, chunk_size: int = 4 * MiB) -> Iterator[bytes]:
        """The file's bytes read in chunks of ``chunk_size``."""
        with open(self.root / name, "rb") as fh:
            while chunk := fh.read(chunk_size):
                yield chunk

    def close(self) -> None:
        """Nothing to release: each file is opened only while it is read."""
        return None


def _check_entry_name(name: str) -> None:
    if name.startswith(("/", "\\")) or "\\" in name or (len(name) > 1 and name[1] == ":"):
        raise ArtifactError(f"zip entry {name!r} has an absolute path; refused", entry=name)
    if any(part in ("..", ".") for part in PurePosixPath(name).parts) or "\x00" in name:
        raise ArtifactError(f"zip entry {name!r} escapes the bundle ('..'); refused", entry=name)


class ZipSource:
    """A bundle zip, checked entry by entry before anything is decompressed."""

    def __init__(
        self, fileobj: BinaryIO, limits: BundleLimits, owned: BinaryIO | None = None
    ) -> None:
        self._owned = owned
        try:
            self._zip = zipfile.ZipFile(fileobj)
            infos = self._zip.infolist()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as exc:
            raise ArtifactError(f"not a valid bundle zip (truncated or corrupt?): {exc}") from None
        if len(infos) > limits.max_entries:
            raise ArtifactError(f"zip has {len(infos)} entries; at most {limits.max_entries}")
        for info in infos:
            _check_entry_name(info.filename)
            check_regular_entry(info)
        files = [i for i in infos if not i.is_dir()]
        prefix = _common_dir(files)
        self._infos: dict[str, zipfile.ZipInfo] = {}
        total = 0
        for info in files:
            name = info.filename[len(prefix) :]
            if "/" in name:
                raise ArtifactError(f"zip entry {info.filename!r} is in a sub-directory")
            if name in self._infos:
                raise ArtifactError(f"zip entry {name!r} appears twice")
            _check_entry_limits(info, limits)
            total += info.file_size
            self._infos[name] = info
        if total > limits.max_total_bytes:
            raise ArtifactError(
                f"zip expands to {total} bytes; the limit is {limits.max_total_bytes}",
                total=total,
            )

    def names(self) -> list[str]:
        """The entries' names, sorted, with a shared top-level directory removed."""
        return sorted(self._infos)

    def iter_chunks(self, name: str, chunk_size: int = 4 * MiB) -> Iterator[bytes]:
        """The entry's decompressed bytes in chunks; ArtifactError if it is corrupt."""
        try:
            with self._zip.open(self._infos[name]) as fh:
                while chunk := fh.read(chunk_size):
                    yield chunk
        except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
            raise ArtifactError(f"zip entry {name!r} is corrupt: {exc}") from None
        except Exception as exc:  # zlib.error and decompressor failures have no common base
            raise ArtifactError(f"zip entry {name!r} cannot be read: {exc}") from None

    def close(self) -> None:
        """Close the zip, and the file it was opened from when the source owns it."""
        self._zip.close()
        if self._owned is not None:
            self._owned.close()


def _common_dir(files: Sequence[zipfile.ZipInfo]) -> str:
    """A single top-level directory shared by every entry (``skill/manifest.json``), or ''."""
    tops = {f.filename.split("/", 1)[0] for f in files if "/" in f.filename}
    if len(tops) == 1 and all("/" in f.filename for f in files):
        return tops.pop() + "/"
    return ""


def _check_entry_limits(info: zipfile.ZipInfo, limits: BundleLimits) -> None:
    if info.flag_bits & 0x1:
        raise ArtifactError(f"zip entry {info.filename!r} is encrypted; refused")
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise ArtifactError(
            f"zip entry {info.filename!r} uses compression method {info.compress_type}; "
            "only stored and deflate are accepted"
        )
    if info.file_size > limits.max_total_bytes:
        raise ArtifactError(
            f"zip entry {info.filename!r} expands to {info.file_size} bytes; "
            f"the limit is {limits.max_total_bytes}"
        )
    ratio = info.file_size / max(info.compress_size, 1)
    if info.file_size >= limits.ratio_min_bytes and ratio > limits.max_ratio:
        raise ArtifactError(
            f"zip entry {info.filename!r} has compression ratio {ratio:.0f}:1, above the "
            f"limit {limits.max_ratio:.0f}:1 (zip bomb?); refused",
            entry=info.filename,
            ratio=ratio,
        )


def open_source(
    source: str | os.PathLike[str] | bytes | BinaryIO | BundleSource, limits: BundleLimits
) -> BundleSource:
    """Open a bundle given as a directory, a zip path, zip bytes or a binary file object (a
    :class:`BundleSource` already open, such as a stored version's files, is used as given)."""
    if isinstance(source, bytes | bytearray | memoryview):
        return ZipSource(io.BytesIO(bytes(source)), limits)
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        if path.is_symlink():
            raise ArtifactError(f"{path} is a symbolic link; refused")
        if path.is_dir():
            return DirSource(path)
        if not path.is_file():
            raise ArtifactError(f"no bundle at {path}")
        fh = open(path, "rb")  # noqa: SIM115 - owned by the ZipSource, closed with it
        try:
            return ZipSource(fh, limits, owned=fh)
        except ArtifactError:
            fh.close()
            raise
    if hasattr(source, "names") and hasattr(source, "iter_chunks"):
        return cast(BundleSource, source)
    if hasattr(source, "read"):
        return ZipSource(source, limits)
    raise ArtifactError(f"cannot read a bundle from a {type(source).__name__}")
