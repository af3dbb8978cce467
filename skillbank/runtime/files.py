"""Reading a policy bundle's files and verifying its manifest (numpy-free, torch-free).

A bundle is a zip (path or bytes) or a directory of plain files: ``manifest.json`` and the
files it lists, each with its sha256. :func:`read_policy_files` reads them within size limits
(no links, no nested paths); :func:`verified_manifest` parses the manifest (bounded nesting),
checks its ``kind`` and ``schema_version`` and every listed file against its sha256, and
refuses files it does not list. The torch policy (:mod:`skillbank.runtime.policy`) and the
ONNX one (:mod:`skillbank.runtime.onnx`) read their bundles through these.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

from skillbank.bounds import check_json_depth
from skillbank.errors import ArtifactError
from skillbank.zipentry import check_regular_entry

POLICY_SCHEMA_VERSION = 1
POLICY_KIND = "composed_policy"
MANIFEST = "manifest.json"
_MAX_FILE = 1 << 30
_MAX_FILES = 256


def read_policy_files(source: str | Path | bytes) -> dict[str, bytes]:
    """The bundle's files by name, from a zip (path or bytes) or a directory, size-limited."""
    if isinstance(source, bytes | bytearray):
        return _read_zip(io.BytesIO(source))
    path = Path(source)
    if path.is_dir():
        files = {}
        for child in sorted(path.iterdir()):
            if child.is_symlink():
                raise ArtifactError(f"policy bundle entry {child.name!r} is a symbolic link")
            if child.is_file() and child.stat().st_size <= _MAX_FILE:
                files[child.name] = child.read_bytes()
        return files
    if not path.is_file():
        raise ArtifactError(f"no policy bundle at {path}")
    with path.open("rb") as handle:
        return _read_zip(handle)


def _read_zip(handle: Any) -> dict[str, bytes]:
    try:
        with zipfile.ZipFile(handle) as archive:
            infos = archive.infolist()
            if len(infos) > _MAX_FILES:
                raise ArtifactError(f"policy bundle has {len(infos)} entries; too many")
            files = {}
            for info in infos:
                name = info.filename
                if "/" in name or "\\" in name or name.startswith(".") or info.is_dir():
                    raise ArtifactError(f"policy bundle entry {name!r} is not a plain file name")
                check_regular_entry(info)
                if info.file_size > _MAX_FILE:
                    raise ArtifactError(f"policy bundle entry {name!r} is too large")
                files[name] = archive.read(info)
            return files
    except zipfile.BadZipFile as exc:
        raise ArtifactError(f"not a policy bundle (bad zip: {exc})") from None


def verified_manifest(
    files: dict[str, bytes],
    name: str = MANIFEST,
    kind: str = POLICY_KIND,
    schema_version: int = POLICY_SCHEMA_VERSION,
) -> dict[str, Any]:
    """The manifest ``name`` of a bundle's files, of ``kind`` and ``schema_version``, with
    every file it lists matching its sha256 and no file unlisted."""
    what = "policy manifest"
    if name not in files:
        raise ArtifactError(f"policy bundle has no {name}")
    try:
        text = files[name].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ArtifactError(f"{what} is not valid JSON: {exc}") from None
    check_json_depth(text, what)
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"{what} is not valid JSON: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("kind") != kind:
        raise ArtifactError(f"not a {kind.replace('_', '-')} manifest")
    if manifest.get("schema_version") != schema_version:
        raise ArtifactError(
            f"unknown policy schema version {manifest.get('schema_version')!r} "
            f"(this skillbank reads {schema_version})"
        )
    listed = manifest.get("files")
    if not isinstance(listed, dict):
        raise ArtifactError("policy manifest lists no files")
    extra = set(files) - set(listed) - {name}
    if extra:
        raise ArtifactError(f"policy bundle holds unlisted files: {sorted(extra)}")
    for file, entry in listed.items():
        if file not in files:
            raise ArtifactError(f"policy bundle is missing {file}")
        if not isinstance(entry, dict) or hashlib.sha256(files[file]).hexdigest() != entry.get(
            "sha256"
        ):
            raise ArtifactError(f"{file} does not match its sha256 in the manifest")
    return manifest
