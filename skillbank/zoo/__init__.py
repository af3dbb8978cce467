"""The zoo: trained robot skills shipped inside the package (``skillbank/zoo/skills``).

Each entry of ``index.json`` names a skill bundle (``skills/<name>.zip``) with its world, spec,
sha256 and size, its training record and the success the bundle's own policy reached when the
zoo was built (validated on seeded episodes). Nothing is downloaded: the bundles are package
data. :func:`register_zoo` uploads them into a registry, idempotently (a skill whose versions
already hold a bundle of the same sha256 is left alone), with the evaluation history and
command of the index added to the stored training record (:func:`supplement`; the bundles'
own ``return_curve`` is empty); :func:`register_known_worlds` uploads
only those whose worlds the registry knows, and says which it skipped and why (a panda skill on
a server without panda-gym).

End-effector skills carry the task's name (``traverse``); joint-control skills (``Plates-v0``,
the thesis' own action space) the suffix ``_joints`` (``traverse_joints``), so that both worlds
live in one registry.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skillbank.errors import ArtifactError, NotFoundError, SkillNotFoundError

ZOO_DIR = Path(__file__).resolve().parent
INDEX = ZOO_DIR / "index.json"


@dataclass(frozen=True)
class ZooEntry:
    """One shipped skill: its bundle and what is known of it."""

    name: str
    world_id: str
    spec: str
    file: str
    sha256: str
    size: int
    training: dict[str, Any]
    validation: dict[str, Any]

    @property
    def path(self) -> Path:
        """Where the bundle lies in the installed package."""
        return ZOO_DIR / "skills" / self.file

    @property
    def success(self) -> float | None:
        """The validated success rate, or None when the entry has none."""
        rate = self.validation.get("success_rate")
        return None if rate is None else float(rate)

    def read_verified(self) -> bytes:
        """The bundle's bytes, checked against the index's sha256."""
        if not self.path.is_file():
            raise ArtifactError(f"zoo skill {self.name!r}: its bundle {self.path} is missing")
        data = self.path.read_bytes()
        if hashlib.sha256(data).hexdigest() != self.sha256:
            raise ArtifactError(f"zoo skill {self.name!r}: bundle does not match its sha256")
        return data


def load_index(path: Path = INDEX) -> dict[str, Any]:
    """The zoo's index document (``{"entries": [...], "command": ..., ...}``)."""
    if not path.is_file():
        return {"entries": []}
    doc: dict[str, Any] = json.loads(path.read_text())
    return doc


def zoo_entries(world: str | None = None) -> list[ZooEntry]:
    """The shipped skills, optionally of one world (its id or the id's last part)."""
    entries = [ZooEntry(**e) for e in load_index()["entries"]]
    if world is not None:
        entries = [e for e in entries if world in (e.world_id, e.world_id.split("/")[-1])]
    return entries


def zoo_entry(name: str) -> ZooEntry:
    """The shipped skill called ``name``; :class:`SkillNotFoundError` naming the known ones."""
    entries = zoo_entries()
    for entry in entries:
        if entry.name == name:
            return entry
    known = [e.name for e in entries]
    raise SkillNotFoundError(f"no zoo skill {name!r}; the zoo has {known}", known=known)


@dataclass(frozen=True)
class Registered:
    """A zoo skill in the registry: its version, and whether this call uploaded it."""

    name: str
    version: int
    created: bool


@dataclass(frozen=True)
class Skipped:
    """A zoo skill not registered, and why (its world is not the registry's)."""

    name: str
    world_id: str
    reason: str


@dataclass(frozen=True)
class ZooRegistration:
    """What :func:`register_known_worlds` did: the skills registered (or already there) and
    those skipped."""

    registered: tuple[Registered, ...]
    skipped: tuple[Skipped, ...]


def register_zoo(client: Any, names: list[str] | None = None) -> list[Registered]:
    """Upload zoo skills (all, or ``names``) through ``client`` (:class:`skillbank.client.Client`).

    A skill whose stored versions already include a bundle with the zoo's sha256 is not
    uploaded again; every name is checked before anything is uploaded.
    """
    return _register(client, [zoo_entry(n) for n in names] if names else zoo_entries())


def register_known_worlds(
    client: Any,
    names: Sequence[str] | None = None,
    advice: Callable[[str], str] | None = None,
) -> ZooRegistration:
    """:func:`register_zoo` for the skills whose worlds the registry knows (``GET /worlds``);
    the others are skipped with the reason, ``advice(world_id)`` appended to it (how the
    server would get the world)."""
    entries = [zoo_entry(n) for n in names] if names else zoo_entries()
    known = {str(w.id) for w in client.list_worlds().data}
    skipped = []
    for entry in entries:
        if entry.world_id not in known:
            hint = advice(entry.world_id) if advice is not None else ""
            reason = f"the registry does not know the world {entry.world_id!r}"
            skipped.append(
                Skipped(entry.name, entry.world_id, reason + (f": {hint}" if hint else ""))
            )
    kept = [e for e in entries if e.world_id in known]
    return ZooRegistration(tuple(_register(client, kept)), tuple(skipped))


def supplement(entry: ZooEntry, index: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """What the index knows of an entry's training and its bundle's record lacks: the
    evaluation ``history`` and the ``command`` that trained it (the entry's, else the
    index's), for the stored training record; the bundle is uploaded as it is (its sha256 is
    the index's)."""
    out: dict[str, Any] = {}
    if entry.training.get("history"):
        out["history"] = list(entry.training["history"])
    command = entry.training.get("command") or (index or load_index()).get("command")
    if command:
        out["command"] = command
    return out or None


def _register(client: Any, entries: list[ZooEntry]) -> list[Registered]:
    for entry in entries:  # a missing or altered bundle is refused before anything is uploaded
        entry.read_verified()
    out = []
    for entry in entries:
        try:
            stored = client.get_skill(entry.name)
        except NotFoundError:
            stored = None
        same = (
            []
            if stored is None
            else [v.version for v in stored.versions if v.bundle_sha256 == entry.sha256]
        )
        if same:
            out.append(Registered(entry.name, max(same), False))
            continue
        version = client.register_skill(entry.path, training_supplement=supplement(entry))
        out.append(Registered(entry.name, int(version.version), True))
    return out
