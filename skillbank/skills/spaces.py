"""JSON descriptions of observation and action spaces, as stored in bundle manifests.

Two forms exist::

    {"type": "box", "shape": [2], "low": [0.0, 0.0], "high": [7.0, 9.0], "dtype": "float32"}
    {"type": "discrete", "n": 5}

An unbounded side of a box is written ``null`` (JSON has no infinity), and read back as
``-inf`` (low) or ``+inf`` (high).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

from skillbank.errors import ArtifactError

BOX_DTYPES = ("float32", "float64", "int64", "int32", "uint8")


class BoxSpace(BaseModel):
    """A box ``{x : low <= x <= high}`` of the given shape; ``None`` bounds are infinite."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    type: Literal["box"] = "box"
    shape: tuple[Annotated[int, Field(ge=0)], ...]
    low: tuple[float | None, ...]
    high: tuple[float | None, ...]
    dtype: Literal["float32", "float64", "int64", "int32", "uint8"] = "float32"

    @model_validator(mode="after")
    def _bounds_fit_shape(self) -> BoxSpace:
        size = math.prod(self.shape)
        if len(self.low) != size or len(self.high) != size:
            raise ValueError(
                f"low and high must have {size} entries (shape {list(self.shape)}), "
                f"got {len(self.low)} and {len(self.high)}"
            )
        for lo, hi in zip(self.low, self.high, strict=True):
            if lo is not None and hi is not None and lo > hi:
                raise ValueError(f"low {lo} exceeds high {hi}")
        return self


class DiscreteSpace(BaseModel):
    """The actions ``0 .. n-1``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    type: Literal["discrete"] = "discrete"
    n: Annotated[int, Field(ge=1)]


SpaceDescription = Annotated[BoxSpace | DiscreteSpace, Field(discriminator="type")]
_SPACE_ADAPTER: TypeAdapter[BoxSpace | DiscreteSpace] = TypeAdapter(SpaceDescription)


def parse_space(description: Any) -> BoxSpace | DiscreteSpace:
    """Validate a space description (a dict); raise :class:`ArtifactError` when malformed."""
    try:
        return _SPACE_ADAPTER.validate_python(description)
    except ValidationError as exc:
        raise ArtifactError(
            f"invalid space description: {_first_error(exc)}", errors=_errors(exc)
        ) from None


def normalize_space(description: Any) -> dict[str, Any]:
    """The canonical JSON dict of a space description (validated)."""
    return parse_space(description).model_dump(mode="json")


def _finite_or_none(values: np.ndarray) -> tuple[float | None, ...]:
    flat = np.asarray(values, dtype=np.float64).reshape(-1)
    return tuple(float(v) if math.isfinite(float(v)) else None for v in flat)


def space_to_dict(space: Any) -> dict[str, Any]:
    """Describe a Gymnasium ``Box`` or ``Discrete`` space as a JSON dict."""
    from gymnasium import spaces  # noqa: PLC0415 (bundles are read without gymnasium)

    if isinstance(space, spaces.Discrete):
        if int(space.start) != 0:
            raise ArtifactError("only Discrete spaces starting at 0 can be described")
        return DiscreteSpace(n=int(space.n)).model_dump(mode="json")
    if isinstance(space, spaces.Box):
        dtype = np.dtype(space.dtype).name
        if dtype not in BOX_DTYPES:
            raise ArtifactError(f"unsupported Box dtype {dtype!r} (supported: {BOX_DTYPES})")
        box = BoxSpace(
            shape=tuple(int(s) for s in space.shape),
            low=_finite_or_none(space.low),
            high=_finite_or_none(space.high),
            dtype=dtype,
        )
        return box.model_dump(mode="json")
    raise ArtifactError(f"cannot describe a space of type {type(space).__name__}")


def space_from_dict(description: Any) -> Any:
    """Rebuild the Gymnasium space a description stands for."""
    from gymnasium import spaces  # noqa: PLC0415 (bundles are read without gymnasium)

    parsed = parse_space(description)
    if isinstance(parsed, DiscreteSpace):
        return spaces.Discrete(parsed.n)
    low = np.array([-np.inf if v is None else v for v in parsed.low], dtype=np.float64)
    high = np.array([np.inf if v is None else v for v in parsed.high], dtype=np.float64)
    return spaces.Box(
        low=low.reshape(parsed.shape).astype(parsed.dtype),
        high=high.reshape(parsed.shape).astype(parsed.dtype),
        shape=parsed.shape,
        dtype=np.dtype(parsed.dtype),
    )


def _errors(exc: ValidationError) -> list[dict[str, Any]]:
    return [
        {"loc": [str(p) for p in err["loc"]], "msg": err["msg"]}
        for err in exc.errors(include_url=False)
    ]


def _first_error(exc: ValidationError) -> str:
    err = exc.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in err["loc"])
    return f"{loc}: {err['msg']}" if loc else str(err["msg"])
