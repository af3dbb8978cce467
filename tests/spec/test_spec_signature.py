"""State signatures: building, canonical dicts, validation, actionability."""

from __future__ import annotations

import json
from typing import Any

import pytest

from skillbank.errors import SignatureError, SpecSyntaxError, UnknownPredicateError
from skillbank.spec import Atom, StateSignature, parse

ROBOT_FIELDS: dict[str, int | tuple[int, int]] = {
    "p_ee": (19, 22),
    "q": (0, 7),
    "p_r": (7, 10),
    "p_g": (10, 13),
    "p_b": (13, 16),
    "p_h": (16, 19),
}
ROBOT_PREDICATES: dict[str, str | tuple[str, bool]] = {
    "psi_r": "norm(p_r - p_ee) < 0.05",
    "psi_h": "norm(p_h - p_ee) < 0.05",
    "hand_in_sight": ("0.3 < p_h[0] < 0.7 & 0.1 < p_h[1] < 0.5", False),
}


def robot() -> StateSignature:
    return StateSignature.build(22, ROBOT_FIELDS, ROBOT_PREDICATES)


def test_build_orders_fields_by_position_and_predicates_by_name() -> None:
    sig = robot()
    assert sig.dim == 22
    assert sig.field_names == ("q", "p_r", "p_g", "p_b", "p_h", "p_ee")
    assert sig.predicate_names == ("hand_in_sight", "psi_h", "psi_r")
    assert sig.field_slots["p_ee"] == (19, 22)
    assert sig.predicate("psi_r").definition == parse("norm(p_r - p_ee) < 0.05")


def test_dict_round_trip_is_canonical_and_json_safe() -> None:
    sig = robot()
    data = sig.to_dict()
    assert json.loads(json.dumps(data)) == data
    assert data["fields"]["q"] == [0, 7]
    assert data["predicates"]["hand_in_sight"] == {
        "definition": "0.3 < p_h[0] < 0.7 & 0.1 < p_h[1] < 0.5",
        "actionable": False,
    }
    again = StateSignature.from_dict(json.loads(json.dumps(data)))
    assert again == sig
    assert hash(again) == hash(sig)
    # Building from differently ordered (and differently spaced) input gives the same dict.
    shuffled = StateSignature.build(
        22,
        dict(reversed(list(ROBOT_FIELDS.items()))),
        {"psi_h": "norm( p_h-p_ee )<0.05", **ROBOT_PREDICATES},
    )
    assert shuffled.to_dict() == data


def test_scalar_fields() -> None:
    sig = StateSignature.build(2, {"x": 0, "y": 1}, {"r": "(1 < x < 3) & (1 < y < 3)"})
    assert sig.to_dict()["fields"] == {"x": 0, "y": 1}
    assert sig.to_dict()["predicates"]["r"]["definition"] == "1 < x < 3 & 1 < y < 3"
    assert sig.to_dict()["predicates"]["r"]["actionable"] is True


def test_is_actionable() -> None:
    sig = robot()
    assert sig.is_actionable(Atom("psi_r"))
    assert not sig.is_actionable(Atom("hand_in_sight"))
    assert sig.is_actionable(parse("p_ee[2] > 0.1"))  # type: ignore[arg-type]
    with pytest.raises(UnknownPredicateError):
        sig.is_actionable(Atom("psi_x"))


@pytest.mark.parametrize(
    ("dim", "fields", "predicates", "message"),
    [
        (0, {"x": 0}, {}, "dim must be a positive integer"),
        (3, {"x": 3}, {}, "index 3 is outside 0..2"),
        (3, {"x": -1}, {}, "outside"),
        (3, {"x": (2, 5)}, {}, "0 <= start < stop <= 3"),
        (3, {"x": (2, 2)}, {}, "start < stop"),
        (3, {"x": True}, {}, "expected an index"),
        (3, {"x": "0"}, {}, "expected an index"),
        (3, {"X": 0}, {}, "is a keyword"),
        (3, {"true": 0}, {}, "is a keyword"),
        (3, {"norm": 0}, {}, "name of a function"),
        (3, {"2x": 0}, {}, "not an identifier"),
        (3, {"x": 0}, {"x": "x < 1"}, "names both a field and a predicate"),
        (3, {"x": 0}, {"F": "x < 1"}, "is a keyword"),
        (3, {"x": 0}, {"p": "F x < 1"}, "temporal formula"),
        (3, {"x": 0}, {"p": "x < 1 U x > 2"}, "temporal formula"),
        (3, {"x": 0}, {"p": "y < 1"}, "unknown field 'y'"),
        (3, {"x": 0}, {"p": "x < 1", "q": "p & x > 0"}, "may not refer to the predicate"),
        (3, {"x": 0, "v": (1, 3)}, {"p": "v < 1"}, "scalar on each side"),
        (3, {"x": 0, "v": (1, 3)}, {"p": "v[2] < 1"}, "out of range"),
        (3, {"x": 0}, {"p": ("x < 1", "yes")}, "actionable must be a bool"),
        (3, {"x": 0}, {"p": 5}, "expected a definition text"),
    ],
)
def test_bad_signatures(
    dim: int, fields: dict[str, Any], predicates: dict[str, Any], message: str
) -> None:
    with pytest.raises(SignatureError, match=message):
        StateSignature.build(dim, fields, predicates)


def test_bad_definition_text_is_a_positioned_syntax_error() -> None:
    with pytest.raises(SpecSyntaxError) as info:
        StateSignature.build(1, {"x": 0}, {"p": "x <"})
    assert "predicate 'p'" in str(info.value)
    assert (info.value.line, info.value.column) == (1, 4)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("schema_version"), "schema_version"),
        (lambda d: d.update(schema_version=2), "schema_version"),
        (lambda d: d.update(extra=1), "unknown signature keys"),
        (lambda d: d.update(fields=[1, 2]), "'fields' must be a mapping"),
        (lambda d: d.update(predicates={"p": "x < 1"}), "must be {'definition'"),
        (lambda d: d["fields"].update(q=[0, 70]), "stop <= 22"),
        (lambda d: d.update(dim="22"), "dim must be a positive integer"),
    ],
)
def test_from_dict_validates(mutate: Any, message: str) -> None:
    data = robot().to_dict()
    mutate(data)
    with pytest.raises(SignatureError, match=message):
        StateSignature.from_dict(data)


def test_signatures_are_frozen() -> None:
    sig = robot()
    with pytest.raises(AttributeError):
        sig.dim = 3  # type: ignore[misc]
