"""A bundle's world against the server's: known, the same fingerprint, the same packages.

The server knows the worlds of its own configuration only (the built-ins, installed packages'
entry points, ``SKILLBANK_WORLD_PATH``), read when it starts; a bundle names its world by id
and nothing it says is ever imported. A bundle records the world it was trained in (bundle
schema 2): its fingerprint, the identity document the fingerprint hashes, and the versions
of the world's packages. Registration then

* refuses a world the server does not know (:class:`WorldError`: the id, close matches and
  how an operator adds a world);
* refuses a different world fingerprint, naming the parts of the definition that differ (env,
  kwargs, observation, fields, constants, predicates, episode handling), unless the upload
  accepts the mismatch, which is then recorded as a warning on the version;
* records different package versions as a warning on the version.

A bundle that records no world (schema 1: the zoo's) is taken to be of the built-in world of
its id, with that world's fingerprint and package versions.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from skillbank.errors import WorldError
from skillbank.skills.bundle import BundleManifest

#: The part of a world definition each key of its identity document belongs to.
IDENTITY_PARTS: Mapping[str, str] = {
    "env": "env",
    "entry_point": "env",
    "kwargs": "kwargs",
    "observation": "observation",
    "constants": "constants",
    "labels": "predicates",
    "episode_steps": "episode handling",
    "episode_steps_kwarg": "episode handling",
    "termination": "episode handling",
}
SIGNATURE_PARTS: Mapping[str, str] = {
    "fields": "fields",
    "predicates": "predicates",
    "dim": "observation",
}
MISMATCH_WARNING = "world_mismatch_accepted"
PACKAGES_WARNING = "package_versions_differ"
_MAX_DIFFERENCES = 32
_MAX_SHOWN = 120


@dataclass(frozen=True)
class WorldCheck:
    """What registration records of a bundle's world.

    :param world_fingerprint: the fingerprint the bundle records (or, recording none, the
        built-in world's).
    :param package_versions: the package versions the bundle records (or the built-in's).
    :param warnings: what was accepted: ``{"code", "message", "details"}`` each.
    :param server_fingerprint: the server's world's fingerprint.
    :param server_package_versions: the server's world's package versions.
    :param definition: the server's world definition (``WorldDefinition.to_json()``).
    """

    world_fingerprint: str
    package_versions: Mapping[str, str]
    warnings: tuple[Mapping[str, Any], ...] = ()
    server_fingerprint: str = ""
    server_package_versions: Mapping[str, str] = field(default_factory=dict)
    definition: Mapping[str, Any] = field(default_factory=dict)


def server_world(world_id: str) -> Any:
    """The :class:`skillbank.worlds.World` of this server that a bundle's ``world_id`` names
    (by its id, never an alias, never a file); :class:`WorldError` otherwise, with close
    matches and how an operator adds a world. Only the catalog read at start is consulted:
    nothing named in ``world_id`` is imported or opened."""
    # the worlds import gymnasium; the registry loads without it
    from skillbank import worlds  # noqa: PLC0415

    if world_id.endswith(".toml"):
        raise WorldError(
            f"a bundle names its world by id, and {world_id!r} is a world file's name: a "
            "world file is local. This server takes worlds only from its own configuration "
            f"(a world file in {worlds.WORLD_PATH_VARIABLE} or a package's "
            f"'{worlds.ENTRY_POINT_GROUP}' entry point, read at start)",
            world_id=world_id,
        )
    catalog = worlds.default_catalog()
    if world_id not in catalog.ids():
        known = catalog.resolve_id(world_id)  # an unknown id is refused here
        raise WorldError(
            f"a bundle names its world by id: {world_id!r} is an alias of {known!r}",
            world_id=world_id,
        )
    return catalog.get(world_id)


def check_world(manifest: BundleManifest, accept_mismatch: bool = False) -> WorldCheck:
    """Compare the bundle's world record with the server's world (see the module docstring);
    ``accept_mismatch`` registers a different fingerprint with a warning instead."""
    world = server_world(manifest.world_id)
    server_fp, server_packages = world.fingerprint, dict(world.package_versions)
    if manifest.records_world:
        fingerprint, packages = manifest.world_fingerprint, dict(manifest.world_package_versions)
    elif world.built_in:
        fingerprint, packages = server_fp, server_packages
    else:
        raise WorldError(
            f"the bundle records no world fingerprint (bundle schema 1), so it is taken to be "
            f"of a built-in world, and {manifest.world_id!r} is not one here: train it again "
            "with this skillbank to record its world",
            world_id=manifest.world_id,
        )
    warnings: list[Mapping[str, Any]] = []
    if fingerprint != server_fp:
        server_identity = world.definition.identity(world.signature)
        refusal = _mismatch(manifest, server_fp, server_identity)
        if not accept_mismatch:
            raise refusal
        warnings.append(
            {"code": MISMATCH_WARNING, "message": refusal.message, "details": refusal.details}
        )
    differing = package_differences(packages, server_packages)
    if differing:
        shown = ", ".join(
            f"{d['package']} {d['bundle'] or 'absent'} (here {d['server'] or 'absent'})"
            for d in differing
        )
        warnings.append(
            {
                "code": PACKAGES_WARNING,
                "message": f"trained with other package versions than this server's: {shown}",
                "details": {"differences": differing},
            }
        )
    return WorldCheck(
        fingerprint,
        packages,
        tuple(warnings),
        server_fp,
        server_packages,
        world.definition.to_json(),
    )


def package_differences(
    bundle: Mapping[str, str], server: Mapping[str, str]
) -> list[dict[str, str | None]]:
    """``{"package", "bundle", "server"}`` for each distribution whose version differs
    (``None``: not recorded on that side), by name."""
    return [
        {"package": name, "bundle": bundle.get(name), "server": server.get(name)}
        for name in sorted(set(bundle) | set(server))
        if bundle.get(name) != server.get(name)
    ]


def identity_differences(
    bundle: Mapping[str, Any], server: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """``{"part", "key", "bundle", "server"}`` for each key of two world identity documents
    whose values differ (``part``: :data:`IDENTITY_PARTS`; values shortened), at most
    :data:`_MAX_DIFFERENCES`."""
    out: list[dict[str, Any]] = []
    for key in sorted(set(bundle) | set(server)):
        if key == "signature":
            mine, theirs = _mapping(bundle.get(key)), _mapping(server.get(key))
            for sub in sorted(set(mine) | set(theirs)):
                part = SIGNATURE_PARTS.get(sub, "fields")
                _compare(out, part, f"signature.{sub}", mine.get(sub), theirs.get(sub), 1)
        else:
            part = IDENTITY_PARTS.get(key, key)
            _compare(out, part, key, bundle.get(key), server.get(key), 1)
    return out[:_MAX_DIFFERENCES]


def _mapping(value: Any) -> Mapping[str, Any]:
    return value if isinstance(value, Mapping) else {}


def _compare(out: list[dict[str, Any]], part: str, key: str, a: Any, b: Any, depth: int) -> None:
    """Append the differences of ``a`` and ``b`` at ``key``, one level into mappings (a
    field, a predicate, a constant by name)."""
    if _canonical(a) == _canonical(b) or len(out) >= _MAX_DIFFERENCES:
        return
    if depth > 0 and isinstance(a, Mapping) and isinstance(b, Mapping):
        for sub in sorted(set(a) | set(b), key=str):
            _compare(out, part, f"{key}.{sub}", a.get(sub), b.get(sub), depth - 1)
        return
    out.append({"part": part, "key": key, "bundle": _shown(a), "server": _shown(b)})


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def _shown(value: Any) -> Any:
    text = _canonical(value)
    return value if len(text) <= _MAX_SHOWN else text[:_MAX_SHOWN] + "..."


def _mismatch(
    manifest: BundleManifest, server_fp: str, server_identity: Mapping[str, Any]
) -> WorldError:
    """The refusal of a bundle whose world fingerprint is not the server's."""
    wid = manifest.world_id
    if manifest.world_identity is None:
        differences: list[dict[str, Any]] = []
        which = "the bundle records the fingerprint only, so which parts differ is not known"
    else:
        differences = identity_differences(manifest.world_identity, server_identity)
        parts = sorted({d["part"] for d in differences})
        keys = ", ".join(d["key"] for d in differences[:6])
        more = f" and {len(differences) - 6} more" if len(differences) > 6 else ""
        which = f"they differ in {', '.join(parts)} ({keys}{more})"
    return WorldError(
        f"the bundle was trained in another definition of world {wid!r} than this server's "
        f"(world fingerprint {manifest.world_fingerprint[:12]}..., here "
        f"{server_fp[:12]}...): {which}. Train it in this server's world, or register it "
        "anyway with accept_world_mismatch (skillbank skill register --accept-world-mismatch), "
        "which records the mismatch as a warning on the version (a bundle whose fields, "
        "constants or predicates differ is refused even so: its spec means something else "
        "here)",
        world_id=wid,
        reason="world_mismatch",
        bundle_fingerprint=manifest.world_fingerprint,
        server_fingerprint=server_fp,
        parts=sorted({d["part"] for d in differences}),
        differences=differences,
    )
