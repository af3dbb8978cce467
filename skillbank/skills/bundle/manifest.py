"""``manifest.json`` of a skill bundle: the pydantic model and its strict (de)serialisation.

Schema version 2 (what is written) adds to version 1 the world's record, made when the skill
was trained: its ``world_fingerprint`` (and the ``world_identity`` it hashes, so that a
registry can say which parts of two definitions differ), the ``world_package_versions`` and
the ``observation_layout`` (how the env's own observation becomes the state vector); room for
``lineage`` (the skills a skill was made from) and the card's ``description``, ``license`` and
``citation``. Version 1 manifests (the zoo's) are still read; they record no world, which
readers then take to be the built-in world of their id, whose observation is the state
vector itself (:meth:`BundleManifest.layout`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Annotated, Any, Literal, Self, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from skillbank.bounds import check_json_depth, check_json_text, finite_float
from skillbank.errors import ArtifactError, SkillbankError
from skillbank.layout import ObservationLayout, box_layout
from skillbank.skills.spaces import normalize_space

SCHEMA_VERSION: Literal[2] = 2
#: The manifest versions this skillbank reads.
SCHEMA_VERSIONS: tuple[int, ...] = (1, 2)
MANIFEST_FILE = "manifest.json"
CRITIC_FILE = "critic.safetensors"
ACTOR_FILE = "actor.safetensors"
REPLAY_FILE = "replay.safetensors"
METRICS_FILE = "metrics.json"
BUNDLE_FILES = (ACTOR_FILE, CRITIC_FILE, METRICS_FILE, REPLAY_FILE)
REPLAY_TENSORS = ("obs", "actions", "rewards", "next_obs", "terminated", "fspa_q", "fspa_next_q")

# Skill names appear in URLs and in composition queries (``a & (b | c@2)``), hence identifiers.
NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,63}$"
TensorDType = Literal[
    "bool",
    "float16",
    "float32",
    "float64",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "uint16",
    "uint32",
    "uint64",
]
CriticKind = Literal["tabular", "mlp_q", "twin_q"]
TENSOR_DTYPES: tuple[str, ...] = get_args(TensorDType)
CRITIC_KINDS: tuple[str, ...] = get_args(CriticKind)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TensorInfo(_Strict):
    """dtype (numpy name) and shape of one stored tensor."""

    dtype: TensorDType
    shape: tuple[Annotated[int, Field(ge=0)], ...]


class FileInfo(_Strict):
    """What the manifest promises about one file of the bundle."""

    sha256: Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
    size: Annotated[int, Field(ge=0)]
    tensors: dict[str, TensorInfo] = Field(default_factory=dict)


class ModelSpec(_Strict):
    """An architecture description: a kind and the parameters that rebuild the network."""

    kind: Annotated[str, Field(min_length=1, max_length=64)]
    arch: dict[str, Any] = Field(default_factory=dict)


class CriticSpec(ModelSpec):
    """A critic's description; ``kind`` is one of :data:`CRITIC_KINDS`."""

    kind: CriticKind


PACKAGE_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$"
MAX_PACKAGES = 64
#: The most cells a Discrete observation's grid may have (its coordinates are tabulated).
MAX_LAYOUT_CELLS = 2**20
_LAYOUT_KEYS = frozenset({"kind", "size", "keys", "grid", "labels", "constants"})
PackageName = Annotated[str, Field(pattern=PACKAGE_PATTERN)]
PackageVersion = Annotated[str, Field(min_length=1, max_length=64)]


class LineageParent(_Strict):
    """A skill version this one was made from, and what it was to it (``role``)."""

    name: Annotated[str, Field(pattern=NAME_PATTERN)]
    version: Annotated[int, Field(ge=1, le=2**31 - 1)]
    role: Annotated[str, Field(min_length=1, max_length=64)] = "parent"
    #: the sha256 of the parent's bundle, where it is known
    bundle_sha256: Annotated[str, Field(pattern=r"^([0-9a-f]{64})?$")] = ""


class Lineage(_Strict):
    """How a skill was made from others: ``method`` (``fine_tune``, ...), its ``parents`` and
    facts of the method (``details``)."""

    method: Annotated[str, Field(min_length=1, max_length=64)]
    parents: Annotated[tuple[LineageParent, ...], Field(max_length=64)] = ()
    details: dict[str, Any] = Field(default_factory=dict)


def identity_fingerprint(identity: Mapping[str, Any]) -> str:
    """The world fingerprint of a world's identity document: ``sha256`` of its canonical JSON,
    as :meth:`skillbank.worlds.WorldDefinition.fingerprint_for` computes it."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _canonical(doc: Any) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"))


def check_layout(doc: Mapping[str, Any]) -> ObservationLayout:
    """An ``observation_layout`` document read as an :class:`ObservationLayout` (ValueError
    for unknown keys, a grid too large to tabulate, or anything the layout refuses)."""
    unknown = sorted(set(doc) - _LAYOUT_KEYS)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in an observation layout")
    grid = doc.get("grid", [])
    if isinstance(grid, list) and all(isinstance(n, int) and n > 0 for n in grid):
        cells = 1
        for n in grid:
            cells *= n
            if cells > MAX_LAYOUT_CELLS:
                raise ValueError(f"a grid of more than {MAX_LAYOUT_CELLS} cells {grid}")
    try:
        return ObservationLayout.from_json(doc)
    except SkillbankError as exc:
        raise ValueError(str(exc)) from None


#: The fields schema version 1 lacks (a version-1 manifest holding any of them is refused).
SCHEMA_2_FIELDS = (
    "world_fingerprint",
    "world_identity",
    "world_package_versions",
    "observation_layout",
    "lineage",
    "description",
    "license",
    "citation",
)


class BundleManifest(_Strict):
    """Content of ``manifest.json`` (schema version 2, or 1 as read from older bundles).

    ``files`` is filled in by :func:`save_bundle`; on load it must list exactly the files
    present besides the manifest. ``world_fingerprint`` empty means that the bundle records
    no world (version 1, or made by hand); ``world_identity``, where given, is what the
    fingerprint hashes and must hash to it.
    """

    schema_version: Literal[1, 2] = SCHEMA_VERSION
    name: Annotated[str, Field(pattern=NAME_PATTERN)]
    version_label: Annotated[str, Field(max_length=128)] = ""
    spec: Annotated[str, Field(min_length=1, max_length=65536)]
    world_id: Annotated[str, Field(min_length=1, max_length=128)]
    signature: dict[str, Any]
    fspa: dict[str, Any]
    observation_space: dict[str, Any]
    action_space: dict[str, Any]
    algorithm: Annotated[str, Field(min_length=1, max_length=64)]
    config: dict[str, Any] = Field(default_factory=dict)
    discount: Annotated[float, Field(ge=0.0, le=1.0)]
    reward_mode: Annotated[str, Field(min_length=1, max_length=64)]
    critic: CriticSpec
    actor: ModelSpec | None = None
    training_record: dict[str, Any] = Field(default_factory=dict)
    files: dict[str, FileInfo] = Field(default_factory=dict)
    # ---- schema version 2 ----
    world_fingerprint: Annotated[str, Field(pattern=r"^([0-9a-f]{64})?$")] = ""
    world_identity: dict[str, Any] | None = None
    world_package_versions: Annotated[
        dict[PackageName, PackageVersion], Field(max_length=MAX_PACKAGES)
    ] = Field(default_factory=dict)
    observation_layout: dict[str, Any] | None = None
    lineage: Lineage | None = None
    description: Annotated[str, Field(max_length=4096)] = ""
    license: Annotated[str, Field(max_length=256)] = ""
    citation: Annotated[str, Field(max_length=8192)] = ""

    @field_validator("observation_layout")
    @classmethod
    def _layout(cls, value: dict[str, Any] | None) -> dict[str, Any] | None:
        return None if value is None else check_layout(value).to_json()

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        if self.schema_version == 1:
            given = [f for f in SCHEMA_2_FIELDS if f in self.model_fields_set]
            if given:
                raise ValueError(f"schema_version 1 has no field(s) {given}")
            return self
        if self.world_identity is not None:
            if identity_fingerprint(self.world_identity) != self.world_fingerprint:
                raise ValueError("world_identity does not hash to world_fingerprint")
            if _canonical(self.world_identity.get("signature")) != _canonical(self.signature):
                raise ValueError("world_identity holds another signature than the manifest's")
        if self.observation_layout is not None:
            doc = self.observation_layout  # checked by _layout already
            dim = doc["size"] + len(doc["labels"]) + len(doc["constants"])
            if dim != self.signature.get("dim"):
                raise ValueError(
                    f"observation_layout gives {dim} state values, the signature describes "
                    f"{self.signature.get('dim')}"
                )
        return self

    @property
    def records_world(self) -> bool:
        """Whether the bundle records the world it was trained in (its fingerprint)."""
        return bool(self.world_fingerprint)

    def layout(self) -> ObservationLayout:
        """How the env's observation becomes the state vector: the recorded layout, or for a
        bundle without one (version 1) the observation as the state vector itself (a Box of
        the signature's ``dim``)."""
        if self.observation_layout is not None:
            return check_layout(self.observation_layout)
        return box_layout(int(self.signature["dim"]))

    @field_validator("observation_space", "action_space")
    @classmethod
    def _space(cls, value: dict[str, Any]) -> dict[str, Any]:
        try:
            return normalize_space(value)
        except ArtifactError as exc:
            raise ValueError(str(exc)) from None

    @field_validator("files")
    @classmethod
    def _known_files(cls, value: dict[str, FileInfo]) -> dict[str, FileInfo]:
        unknown = sorted(set(value) - set(BUNDLE_FILES))
        if unknown:
            raise ValueError(f"unknown file(s) {unknown}; a bundle holds only {BUNDLE_FILES}")
        return value


def manifest_bytes(manifest: BundleManifest) -> bytes:
    """Canonical JSON bytes of a manifest (sorted keys, no NaN/inf)."""
    # a version-1 manifest is written as version 1 was, without the later fields
    exclude = set(SCHEMA_2_FIELDS) if manifest.schema_version == 1 else None
    try:
        text = json.dumps(
            manifest.model_dump(mode="json", exclude=exclude),
            sort_keys=True,
            indent=2,
            allow_nan=False,
        )
    except ValueError as exc:
        raise ArtifactError(f"manifest is not JSON-safe: {exc}") from None
    return text.encode("utf-8") + b"\n"


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not valid JSON")


def parse_json_object(data: bytes, what: str) -> dict[str, Any]:
    """Parse strict JSON that must be an object: no NaN/Infinity, bounded nesting, and only
    values every store can hold (:func:`~skillbank.bounds.finite_float`,
    :func:`~skillbank.bounds.check_json_text`)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ArtifactError(f"{what} is not valid JSON: {exc}") from None
    check_json_depth(text, what)
    check_json_text(text, what)
    try:
        value = json.loads(text, parse_constant=_reject_constant, parse_float=finite_float)
    except ValueError as exc:
        raise ArtifactError(f"{what} is not valid JSON: {exc}") from None
    if not isinstance(value, dict):
        raise ArtifactError(f"{what} must be a JSON object, not {type(value).__name__}")
    return value


def parse_manifest(data: bytes) -> BundleManifest:
    """Parse and validate ``manifest.json``; unknown schema versions are refused."""
    raw = parse_json_object(data, MANIFEST_FILE)
    version = raw.get("schema_version")
    if isinstance(version, bool) or version not in SCHEMA_VERSIONS:
        raise ArtifactError(
            f"unsupported bundle schema_version {version!r}; "
            f"this skillbank reads schema_version {' and '.join(map(str, SCHEMA_VERSIONS))}",
            schema_version=version,
        )
    try:
        return BundleManifest.model_validate(raw)
    except ValidationError as exc:
        errors = [
            {"loc": ".".join(str(p) for p in e["loc"]), "msg": e["msg"]}
            for e in exc.errors(include_url=False)
        ]
        first = errors[0]
        raise ArtifactError(
            f"invalid {MANIFEST_FILE}: {first['loc']}: {first['msg']}"
            + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""),
            errors=errors,
        ) from None
