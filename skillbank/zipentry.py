"""The check of a zip entry's file type, shared by the skill-bundle and policy-bundle readers.

It depends on nothing but the standard library, since the policy runtime reads zips without
the rest of skillbank.
"""

from __future__ import annotations

import stat
import zipfile

from skillbank.errors import ArtifactError


def check_regular_entry(info: zipfile.ZipInfo) -> None:
    """Refuse a zip entry whose Unix mode marks it as a symbolic link or other special file.

    Unzip tools recreate such entries as links (to anywhere), devices or FIFOs. The mode is
    the high 16 bits of the external attributes; zero (no mode recorded) means a plain file,
    and a directory mode is accepted on directory entries (a name ending in ``/``) only.
    """
    kind = stat.S_IFMT(info.external_attr >> 16)
    if kind == stat.S_IFLNK:
        raise ArtifactError(
            f"zip entry {info.filename!r} is a symbolic link; refused", entry=info.filename
        )
    if kind not in (0, stat.S_IFREG) and not (kind == stat.S_IFDIR and info.is_dir()):
        raise ArtifactError(
            f"zip entry {info.filename!r} is not a regular file (mode {kind:o}); refused",
            entry=info.filename,
        )
