"""``manifest.json`` of a skill bundle: the pydantic model and its strict (de)serialisation."""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from skillbank.bounds import check_json_depth, check_json_text, finite_float
from skillbank.errors import ArtifactError
from skillbank.skills.spaces import normalize_space

SCHEMA_VERSION: Literal[1] = 1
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


class BundleManifest(_Strict):
    """Content of ``manifest.json`` (schema version 1).

    ``files`` is filled in by :func:`save_bundle`; on load it must list exactly the files
    present besides the manifest.
    """

    schema_version: Literal[1] = SCHEMA_VERSION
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
    try:
        text = json.dumps(
            manifest.model_dump(mode="json"), sort_keys=True, indent=2, allow_nan=False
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
    if version != SCHEMA_VERSION:
        raise ArtifactError(
            f"unsupported bundle schema_version {version!r}; "
            f"this skillbank reads schema_version {SCHEMA_VERSION}",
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
