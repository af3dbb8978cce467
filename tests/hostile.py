"""Hostile bundles and bodies, and the row counts that show nothing was stored.

Shared by ``tests/api/test_hardening.py`` (through the ASGI app) and ``tests/attack`` (against
a real server). Each edit takes the entries of a valid bundle zip and makes one attack of it.
"""

from __future__ import annotations

import hashlib
import io
import json
import stat
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import sqlalchemy as sa

from skillbank.registry.models import BlobRow, CompositionRow, JobRow, SkillRow, VersionRow
from skillbank.skills.bundle import SkillBundle, save_bundle

Edit = Callable[[dict[str, bytes]], None]


def counts(db: Any) -> dict[str, int]:
    """Rows of the tables an accepted request would write (skills, versions, blobs, ...)."""
    with db.session() as s:
        return {
            model.__tablename__: int(s.scalar(sa.select(sa.func.count()).select_from(model)) or 0)
            for model in (SkillRow, VersionRow, BlobRow, CompositionRow, JobRow)
        }


def error_shape(response: Any) -> dict[str, Any]:
    """Check that an answer (anything with ``json()``) has the error shape; its error object."""
    body = response.json()
    assert set(body) == {"error"}, body
    assert set(body["error"]) == {"code", "message", "details"}, body
    assert isinstance(body["error"]["message"], str) and body["error"]["message"]
    assert isinstance(body["error"]["details"], dict)
    return dict(body["error"])


def zip_bytes(bundle: SkillBundle, tmp_path: Path) -> bytes:
    """The bundle's zip, as saved by ``save_bundle``."""
    path = tmp_path / f"upload-{time.monotonic_ns()}.zip"
    save_bundle(bundle, path)
    return path.read_bytes()


def rezip(data: bytes, edit: Edit, method: int = zipfile.ZIP_STORED) -> bytes:
    """The zip ``data`` with its entries passed through ``edit``."""
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    edit(entries)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=method) as zf:
        for name, content in entries.items():
            zf.writestr(name, content)
    return out.getvalue()


def with_modes(data: bytes, modes: dict[str, int], extra: dict[str, bytes]) -> bytes:
    """The zip ``data`` plus ``extra`` entries, with Unix file modes set per entry."""
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        for name, content in {**entries, **extra}.items():
            info = zipfile.ZipInfo(name)
            info.create_system = 3
            info.external_attr = modes.get(name, stat.S_IFREG | 0o644) << 16
            zf.writestr(info, content)
    return out.getvalue()


def symlink_entry(data: bytes) -> bytes:
    """A zip whose ``metrics.json`` is marked as a symbolic link."""
    return with_modes(data, {"metrics.json": stat.S_IFLNK | 0o777}, {})


def _vouch(entries: dict[str, bytes], name: str, content: bytes) -> None:
    """Replace file ``name`` and make the manifest's hash and size agree (so that it is read)."""
    manifest = json.loads(entries["manifest.json"])
    manifest["files"][name].update(sha256=hashlib.sha256(content).hexdigest(), size=len(content))
    entries["manifest.json"] = json.dumps(manifest).encode()
    entries[name] = content


def deep_manifest(entries: dict[str, bytes]) -> None:
    """A manifest with a value nested 5000 levels deep."""
    text = entries["manifest.json"].decode().rstrip().rstrip("}")
    entries["manifest.json"] = (text + ', "x": ' + "[" * 5000 + "]" * 5000 + "}").encode()


def deep_header(entries: dict[str, bytes]) -> None:
    """A critic whose safetensors header nests 5001 levels deep."""
    header = ('{"__metadata__": {"x": ' + "[" * 5000 + "]" * 5000 + "}}").encode()
    _vouch(entries, "critic.safetensors", len(header).to_bytes(8, "little") + header)


def lying_header(entries: dict[str, bytes]) -> None:
    """A critic whose safetensors header claims to be a terabyte long."""
    _vouch(entries, "critic.safetensors", (10**12).to_bytes(8, "little") + b"{}")


def traversal(entries: dict[str, bytes]) -> None:
    """An entry whose name climbs out of the bundle."""
    entries["../evil.safetensors"] = b"x"


def zip_bomb(entries: dict[str, bytes]) -> None:
    """A replay buffer of 8 MiB of zeros (to be deflated about 1000:1)."""
    entries["replay.safetensors"] = b"\0" * (8 * 1024 * 1024)


def nan_weights(bundle: SkillBundle) -> SkillBundle:
    """The bundle with a critic of NaNs."""
    table = np.full_like(bundle.critic["table"], np.nan)
    return SkillBundle(bundle.manifest, {"table": table}, bundle.actor, bundle.replay)
