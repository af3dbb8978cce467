"""How a world's own observation becomes skillbank's state vector, with numpy alone.

A world's state vector is, in this order: the observation flattened (a Box as it is; a Dict's
named entries, each flattened, in the declared order; a Discrete index as its coordinates in
a row-major grid, or as the index itself), then one robustness value per predicate that a
label function decides, then the world's constants. Predicates read constants like fields;
the constants sit in the state vector so that every evaluator of predicates (the formal
core, the compiled fast path, a downloaded policy) reads them the same way.

The layout travels in bundles and downloaded policies (:meth:`ObservationLayout.to_json`), so
a policy takes the env's observation as the env returns it. This module is shared by the world
layer and the policy runtime, which must not import Gymnasium.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import WorldError

LayoutKind = Literal["box", "dict", "discrete"]
KINDS: tuple[str, ...] = ("box", "dict", "discrete")
#: ``labels(observation part of the state) -> one robustness value per labelled predicate``
LabelFunction = Callable[[NDArray[np.float64]], Sequence[float] | NDArray[Any]]


@dataclass(frozen=True)
class ObservationLayout:
    """The state vector's layout (see the module docstring).

    :param kind: the env's observation space: ``box``, ``dict`` or ``discrete``.
    :param size: how many values the observation itself gives.
    :param keys: for a Dict, ``(key, number of values)`` in the order they are concatenated.
    :param grid: for a Discrete space, the grid whose row-major index it is (empty: the index
        itself is the one value).
    :param labels: the predicates whose robustness a label function gives, in its order.
    :param constants: the constants' values, flattened in their declared order.
    """

    kind: LayoutKind
    size: int
    keys: tuple[tuple[str, int], ...] = ()
    grid: tuple[int, ...] = ()
    labels: tuple[str, ...] = ()
    constants: tuple[float, ...] = ()
    _extra: NDArray[np.float64] = field(init=False, repr=False, compare=False, hash=False)
    _coords: NDArray[np.float64] | None = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise WorldError(f"observation layout kind {self.kind!r} is not one of {KINDS}")
        if self.size < 1:
            raise WorldError(f"an observation needs at least one value, got size {self.size}")
        if self.kind == "dict" and sum(n for _, n in self.keys) != self.size:
            raise WorldError("a Dict layout's entries must add up to its size")
        if self.kind == "discrete" and self.grid and len(self.grid) != self.size:
            raise WorldError("a Discrete layout's grid gives one coordinate per axis")
        object.__setattr__(self, "_extra", np.asarray(self.constants, dtype=np.float64))
        coords = None
        if self.kind == "discrete" and self.grid:
            n = int(np.prod(self.grid))
            coords = np.stack(np.unravel_index(np.arange(n), self.grid), axis=1).astype(np.float64)
        object.__setattr__(self, "_coords", coords)

    @property
    def dim(self) -> int:
        """The state vector's length."""
        return self.size + len(self.labels) + len(self.constants)

    @property
    def passthrough(self) -> bool:
        """Whether the state vector is the observation itself (a Box and nothing added)."""
        return self.kind == "box" and not self.labels and not self.constants

    def observation_part(self, obs: Any) -> NDArray[np.float64]:
        """The observation's own values, flattened (``size`` of them)."""
        if self.kind == "box":
            part = np.asarray(obs, dtype=np.float64).reshape(-1)
        elif self.kind == "dict":
            if not isinstance(obs, Mapping):
                raise WorldError(f"expected a dict observation, got {type(obs).__name__}")
            missing = [k for k, _ in self.keys if k not in obs]
            if missing:
                raise WorldError(f"the observation lacks the entries {missing}")
            part = np.concatenate(
                [np.asarray(obs[k], dtype=np.float64).reshape(-1) for k, _ in self.keys]
            )
        else:
            index = int(np.asarray(obs).reshape(-1)[0])
            if self._coords is None:
                part = np.array([float(index)])
            elif 0 <= index < len(self._coords):
                part = self._coords[index].copy()
            else:
                raise WorldError(f"index {index} is outside the grid {list(self.grid)}")
        if part.shape != (self.size,):
            raise WorldError(f"the observation has {part.size} values, the layout {self.size}")
        return part

    def state(self, obs: Any, labels: LabelFunction | None = None) -> NDArray[np.float64]:
        """The state vector of one observation (``labels`` is required when the layout has
        labelled predicates)."""
        part = self.observation_part(obs)
        if not self.labels and not self.constants:
            return part
        pieces = [part]
        if self.labels:
            if labels is None:
                raise WorldError(
                    f"the predicates {list(self.labels)} come from a label function; "
                    "pass it (load_policy(..., labels=fn))"
                )
            values = np.asarray(labels(part), dtype=np.float64).reshape(-1)
            if values.shape != (len(self.labels),):
                raise WorldError(
                    f"the label function gave {values.size} values for "
                    f"{len(self.labels)} predicates {list(self.labels)}"
                )
            pieces.append(values)
        pieces.append(self._extra)
        return np.concatenate(pieces)

    def states(
        self, obs: Any, labels: LabelFunction | None = None
    ) -> tuple[NDArray[np.float64], bool]:
        """State vectors ``(n, dim)`` of one observation or a batch, and whether it was one.

        A batch is a list of observations, or what a vector env returns: a Box's ``(n, ...)``
        array, a Dict of ``(n, ...)`` arrays, an array of ``n`` Discrete indices.
        """
        if isinstance(obs, list | tuple):
            return np.stack([self.state(o, labels) for o in obs]), False
        if self.kind == "dict" and isinstance(obs, Mapping):
            first, width = self.keys[0]
            n = np.asarray(obs[first]).size // max(width, 1) if first in obs else 1
            if n <= 1:
                return self.state(obs, labels)[None, :], True
            entries = [{k: np.asarray(obs[k])[i] for k, _ in self.keys} for i in range(n)]
            return np.stack([self.state(e, labels) for e in entries]), False
        array = np.asarray(obs)
        one = array.ndim == 0 if self.kind == "discrete" else array.size == self.size
        if one:
            return self.state(array, labels)[None, :], True
        rows = array.reshape(len(array), -1) if self.kind == "box" else array.reshape(-1)
        return np.stack([self.state(r, labels) for r in rows]), False

    def grid_states(self) -> NDArray[np.float64] | None:
        """Every state vector of a Discrete world, row ``i`` for index ``i`` (``None`` for
        other kinds or with labels, whose values the layout cannot know)."""
        if self.kind != "discrete" or self.labels:
            return None
        n = int(np.prod(self.grid)) if self.grid else 0
        if n == 0:
            return None
        coords = self._coords if self._coords is not None else np.zeros((n, 0))
        extra = np.broadcast_to(self._extra, (n, len(self.constants)))
        return np.concatenate([coords, extra], axis=1)

    def to_json(self) -> dict[str, Any]:
        """The JSON form bundles and policies carry."""
        return {
            "kind": self.kind,
            "size": self.size,
            "keys": [[k, n] for k, n in self.keys],
            "grid": list(self.grid),
            "labels": list(self.labels),
            "constants": list(self.constants),
        }

    @staticmethod
    def from_json(doc: Mapping[str, Any]) -> ObservationLayout:
        """Read :meth:`to_json`'s form back; :class:`WorldError` on anything else."""
        try:
            keys = tuple((str(k), int(n)) for k, n in doc.get("keys", []))
            return ObservationLayout(
                kind=doc["kind"],
                size=int(doc["size"]),
                keys=keys,
                grid=tuple(int(v) for v in doc.get("grid", [])),
                labels=tuple(str(v) for v in doc.get("labels", [])),
                constants=tuple(float(v) for v in doc.get("constants", [])),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise WorldError(f"not an observation layout: {exc}") from None


def box_layout(size: int) -> ObservationLayout:
    """The layout of a flat Box observation of ``size`` values (the state vector itself)."""
    return ObservationLayout("box", int(size))
