"""The skill bundle: a directory or zip holding one trained skill, safe to load from anyone.

Layout::

    manifest.json        schema-versioned description (the skill, its world's record, its
                         lineage and card), sha256 + tensor shapes of every file
    critic.safetensors   the critic's weights (required)
    actor.safetensors    the actor's weights (when the manifest names an actor)
    replay.safetensors   obs, actions, rewards, next_obs, terminated, fspa_q, fspa_next_q
    metrics.json         optional free-form metrics

Loading trusts nothing: every file's size and sha256, every tensor's dtype and shape are
checked against the manifest; missing, extra or undeclared files are refused; zip entries are
checked for path traversal and compression bombs. Tensors are read with safetensors only, so
nothing is ever unpickled. Every refusal is an :class:`~skillbank.errors.ArtifactError`.

A bundle's identity is the sha256 of its *canonical zip* (members stored uncompressed, fixed
timestamps, ``manifest.json`` first, the rest sorted by name): the same content always gives
the same bytes, and the registry serves exactly this zip with its digest as ETag.
"""

from skillbank.skills.bundle.io import (
    SkillBundle,
    VerifiedBundle,
    load_bundle,
    save_bundle,
    verify_bundle,
)
from skillbank.skills.bundle.manifest import (
    ACTOR_FILE,
    BUNDLE_FILES,
    CRITIC_FILE,
    CRITIC_KINDS,
    MANIFEST_FILE,
    METRICS_FILE,
    NAME_PATTERN,
    REPLAY_FILE,
    REPLAY_TENSORS,
    SCHEMA_VERSION,
    SCHEMA_VERSIONS,
    BundleManifest,
    CriticSpec,
    FileInfo,
    Lineage,
    LineageParent,
    ModelSpec,
    TensorInfo,
    identity_fingerprint,
    manifest_bytes,
    parse_manifest,
)
from skillbank.skills.bundle.zipformat import (
    DEFAULT_LIMITS,
    BundleFile,
    BundleLimits,
    ZipSegment,
    canonical_order,
    canonical_zip_layout,
    iter_zip_range,
    zip_size,
)

__all__ = [
    "ACTOR_FILE",
    "BUNDLE_FILES",
    "CRITIC_FILE",
    "CRITIC_KINDS",
    "DEFAULT_LIMITS",
    "MANIFEST_FILE",
    "METRICS_FILE",
    "NAME_PATTERN",
    "REPLAY_FILE",
    "REPLAY_TENSORS",
    "SCHEMA_VERSION",
    "SCHEMA_VERSIONS",
    "BundleFile",
    "BundleLimits",
    "BundleManifest",
    "CriticSpec",
    "FileInfo",
    "Lineage",
    "LineageParent",
    "ModelSpec",
    "SkillBundle",
    "TensorInfo",
    "VerifiedBundle",
    "ZipSegment",
    "canonical_order",
    "canonical_zip_layout",
    "identity_fingerprint",
    "iter_zip_range",
    "load_bundle",
    "manifest_bytes",
    "parse_manifest",
    "save_bundle",
    "verify_bundle",
    "zip_size",
]
