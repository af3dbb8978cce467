"""State signatures: the names of an observation vector's fields and of the predicates over them.

A signature says, for a world, which slice of the state vector each field is (``x: 0``,
``p_ee: 19:22``) and which named predicates exist, each with its definition (a propositional
formula over comparisons, e.g. ``norm(p_r - p_ee) < 0.05``) and an ``actionable`` flag (whether
the agent can make it true; the automaton's rewards only follow actionable predicates).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from skillbank.errors import SignatureError, SpecSyntaxError, UnknownPredicateError
from skillbank.spec.ast import (
    BINARY,
    FUNCTIONS,
    UNARY,
    And,
    Atom,
    AtomicFormula,
    Compare,
    FalseF,
    Formula,
    Implies,
    Not,
    Or,
    TrueF,
)
from skillbank.spec.expr import FieldSlot, compile_compare
from skillbank.spec.parser import KEYWORDS, parse

SCHEMA_VERSION = 1
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_PROPOSITIONAL = (Not, And, Or, Implies, TrueF, FalseF, Compare)


@dataclass(frozen=True, slots=True)
class FieldSpec:
    """A named field: the scalar ``state[start]`` (``stop is None``) or ``state[start:stop]``."""

    name: str
    start: int
    stop: int | None = None

    @property
    def width(self) -> int | None:
        """``None`` for a scalar field, else the vector's length."""
        return None if self.stop is None else self.stop - self.start


@dataclass(frozen=True, slots=True)
class PredicateSpec:
    """A named predicate: its propositional definition and whether it is actionable."""

    name: str
    definition: Formula
    actionable: bool = True

    @property
    def text(self) -> str:
        """The definition in canonical text."""
        return str(self.definition)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_name(name: object, kind: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise SignatureError(f"{kind} name {name!r} is not an identifier ([A-Za-z_][A-Za-z0-9_]*)")
    if name in KEYWORDS:
        raise SignatureError(f"{kind} name {name!r} is a keyword ({KEYWORDS[name]})")
    if name in FUNCTIONS:
        raise SignatureError(f"{kind} name {name!r} is the name of a function")
    return name


def _field_spec(name: str, slot: object, dim: int) -> FieldSpec:
    _check_name(name, "field")
    if _is_int(slot):
        index = int(slot)  # type: ignore[call-overload]
        if not 0 <= index < dim:
            raise SignatureError(f"field {name!r}: index {index} is outside 0..{dim - 1}")
        return FieldSpec(name, index)
    if isinstance(slot, tuple | list) and len(slot) == 2 and all(_is_int(v) for v in slot):
        start, stop = int(slot[0]), int(slot[1])
        if not 0 <= start < stop <= dim:
            raise SignatureError(
                f"field {name!r}: slice [{start}, {stop}) must satisfy 0 <= start < stop <= {dim}"
            )
        return FieldSpec(name, start, stop)
    raise SignatureError(
        f"field {name!r}: expected an index (int) or a slice (start, stop), got {slot!r}"
    )


def _walk(formula: Formula) -> list[Formula]:
    nodes, stack = [], [formula]
    while stack:
        node = stack.pop()
        nodes.append(node)
        if isinstance(node, UNARY):
            stack.append(node.operand)
        elif isinstance(node, BINARY):
            stack += [node.right, node.left]
    return nodes


@dataclass(frozen=True)
class StateSignature:
    """The fields of a state vector of length ``dim`` and the named predicates over them.

    Build one with :meth:`build`; it is immutable, hashable, and serialises to a canonical,
    JSON-safe dict (:meth:`to_dict`, :meth:`from_dict`).
    """

    dim: int
    fields: tuple[FieldSpec, ...]
    predicates: tuple[PredicateSpec, ...] = ()
    _slots: dict[str, FieldSlot] = field(init=False, repr=False, compare=False, hash=False)
    _by_name: dict[str, PredicateSpec] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if not _is_int(self.dim) or self.dim < 1:
            raise SignatureError(f"dim must be a positive integer, got {self.dim!r}")
        slots: dict[str, FieldSlot] = {}
        for spec in self.fields:
            checked = _field_spec(
                spec.name, spec.start if spec.stop is None else (spec.start, spec.stop), self.dim
            )
            if spec.name in slots:
                raise SignatureError(f"field {spec.name!r} is defined twice")
            slots[spec.name] = (checked.start, checked.stop)
        object.__setattr__(self, "_slots", slots)
        by_name: dict[str, PredicateSpec] = {}
        for pred in self.predicates:
            _check_name(pred.name, "predicate")
            if pred.name in slots:
                raise SignatureError(f"{pred.name!r} names both a field and a predicate")
            if pred.name in by_name:
                raise SignatureError(f"predicate {pred.name!r} is defined twice")
            self._check_definition(pred)
            by_name[pred.name] = pred
        object.__setattr__(self, "_by_name", by_name)

    def _check_definition(self, pred: PredicateSpec) -> None:
        if not isinstance(pred.actionable, bool):
            raise SignatureError(f"predicate {pred.name!r}: actionable must be true or false")
        for node in _walk(pred.definition):
            if isinstance(node, Atom):
                raise SignatureError(
                    f"predicate {pred.name!r}: a definition may not refer to the predicate "
                    f"{node.name!r}; write its comparisons out"
                )
            if not isinstance(node, _PROPOSITIONAL):
                raise SignatureError(
                    f"predicate {pred.name!r}: a definition is propositional (comparisons with "
                    f"! & | ->), but contains the temporal formula {node}"
                )
            if isinstance(node, Compare):
                try:
                    compile_compare(node, self._slots)
                except (SignatureError, UnknownPredicateError) as exc:
                    raise SignatureError(f"predicate {pred.name!r}: {exc}") from None

    @classmethod
    def build(
        cls,
        dim: int,
        fields: Mapping[str, int | tuple[int, int]],
        predicates: Mapping[str, str | tuple[str, bool]] | None = None,
    ) -> StateSignature:
        """Build a signature from plain values.

        :param dim: length of the state vector.
        :param fields: ``name -> index`` (a scalar) or ``name -> (start, stop)`` (the vector
            slice ``state[start:stop]``).
        :param predicates: ``name -> definition`` or ``name -> (definition, actionable)``; a
            definition is propositional text over comparisons of fields, e.g.
            ``"0.3 < p_h[0] < 0.7 & 0.1 < p_h[1] < 0.5"``. ``actionable`` defaults to True.
        :raises SignatureError: bad names, indices outside ``0..dim-1``, or bad definitions.
        :raises SpecSyntaxError: a definition that does not parse.
        """
        if not _is_int(dim) or dim < 1:
            raise SignatureError(f"dim must be a positive integer, got {dim!r}")
        if not isinstance(fields, Mapping):
            raise SignatureError(f"fields must be a mapping, got {type(fields).__name__}")
        specs = [_field_spec(name, slot, dim) for name, slot in fields.items()]
        specs.sort(key=lambda f: (f.start, f.stop if f.stop is not None else -1, f.name))
        preds = [_predicate_spec(name, value) for name, value in (predicates or {}).items()]
        preds.sort(key=lambda p: p.name)
        return cls(dim, tuple(specs), tuple(preds))

    @property
    def field_names(self) -> tuple[str, ...]:
        """Field names, in order of their place in the state vector."""
        return tuple(f.name for f in self.fields)

    @property
    def predicate_names(self) -> tuple[str, ...]:
        """Predicate names, sorted."""
        return tuple(p.name for p in self.predicates)

    @property
    def field_slots(self) -> Mapping[str, FieldSlot]:
        """``name -> (index, None)`` for scalars, ``name -> (start, stop)`` for vectors."""
        return self._slots

    def predicate(self, name: str) -> PredicateSpec:
        """The named predicate (UnknownPredicateError with close matches if there is none)."""
        if name not in self._by_name:
            raise UnknownPredicateError(name, self._by_name)
        return self._by_name[name]

    def is_actionable(self, atom: AtomicFormula) -> bool:
        """Whether the agent can act on ``atom``: inline comparisons always are."""
        if isinstance(atom, Compare):
            return True
        if isinstance(atom, Atom):
            return self.predicate(atom.name).actionable
        raise SignatureError(f"not an atomic formula: {atom}")

    def check(self, formula: Formula) -> None:
        """Check that every name, index and shape in ``formula`` fits this signature.

        :raises UnknownPredicateError: a predicate or field that is not defined.
        :raises SignatureError: a field used as a predicate, an index out of range, or a
            comparison whose sides are not scalars.
        """
        for node in _walk(formula):
            if isinstance(node, Atom) and node.name not in self._by_name:
                if node.name in self._slots:
                    scalar = self._slots[node.name][1] is None
                    example = f"{node.name} > 0" if scalar else f"norm({node.name}) < 1"
                    raise SignatureError(
                        f"{node.name!r} is a field, not a predicate: compare it (e.g. {example})"
                        f" or use a predicate ({', '.join(self.predicate_names) or 'none defined'})"
                    )
                raise UnknownPredicateError(node.name, self._by_name)
            if isinstance(node, Compare):
                compile_compare(node, self._slots)

    def to_dict(self) -> dict[str, Any]:
        """Canonical JSON-safe form: fields in state order, predicates sorted by name."""
        return {
            "schema_version": SCHEMA_VERSION,
            "dim": self.dim,
            "fields": {
                f.name: f.start if f.stop is None else [f.start, f.stop] for f in self.fields
            },
            "predicates": {
                p.name: {"definition": p.text, "actionable": p.actionable} for p in self.predicates
            },
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StateSignature:
        """Read :meth:`to_dict`'s form back, validating everything (SignatureError otherwise)."""
        if not isinstance(data, Mapping):
            raise SignatureError(f"a signature must be a mapping, got {type(data).__name__}")
        unknown = set(data) - {"schema_version", "dim", "fields", "predicates"}
        if unknown:
            raise SignatureError(f"unknown signature keys: {', '.join(sorted(map(str, unknown)))}")
        if data.get("schema_version") != SCHEMA_VERSION:
            raise SignatureError(
                f"unsupported signature schema_version {data.get('schema_version')!r} "
                f"(expected {SCHEMA_VERSION})"
            )
        fields = data.get("fields")
        if not isinstance(fields, Mapping):
            raise SignatureError("signature 'fields' must be a mapping")
        raw_predicates = data.get("predicates", {})
        if not isinstance(raw_predicates, Mapping):
            raise SignatureError("signature 'predicates' must be a mapping")
        predicates: dict[str, tuple[str, bool]] = {}
        for name, entry in raw_predicates.items():
            if not isinstance(entry, Mapping) or set(entry) != {"definition", "actionable"}:
                raise SignatureError(
                    f"predicate {name!r} must be {{'definition': str, 'actionable': bool}}"
                )
            predicates[name] = (entry["definition"], entry["actionable"])
        return cls.build(data.get("dim"), fields, predicates)  # type: ignore[arg-type]


def _predicate_spec(name: str, value: object) -> PredicateSpec:
    _check_name(name, "predicate")
    if isinstance(value, str):
        text, actionable = value, True
    elif isinstance(value, tuple | list) and len(value) == 2 and isinstance(value[0], str):
        text, actionable = value[0], value[1]
    else:
        raise SignatureError(
            f"predicate {name!r}: expected a definition text or (text, actionable), got {value!r}"
        )
    if not isinstance(actionable, bool):
        raise SignatureError(f"predicate {name!r}: actionable must be a bool, got {actionable!r}")
    try:
        definition = parse(text)
    except SpecSyntaxError as exc:
        raise SpecSyntaxError(
            f"in the definition of predicate {name!r}: {exc.reason}", text, exc.line, exc.column
        ) from None
    return PredicateSpec(name, definition, actionable)
