"""Canonical JSON, the validating reader, and DOT."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from typing import Any

import pytest

from skillbank.automata import FSPA, to_fspa
from skillbank.errors import AutomatonError
from skillbank.spec import StateSignature, parse

SIG = StateSignature.build(
    2, {"x": 0, "y": 1}, {"r": "x > 5", "g": "y > 5", "hand": ("y < 1", False)}
)


def doc(text: str = "(hand -> F g) U r") -> dict[str, Any]:
    return to_fspa(parse(text, SIG), SIG).to_json()


@pytest.mark.parametrize("text", ["F r & F g", "(hand -> F g) U r", "G(x < 3) & F (y >= 6)"])
def test_round_trip_is_exact(text: str) -> None:
    original = doc(text)
    again = FSPA.from_json(json.loads(json.dumps(original)), SIG)
    assert again.to_json() == original
    assert FSPA.from_json(original).to_json() == original  # signature taken from the document


def test_document_content() -> None:
    d = doc()
    assert d["schema_version"] == 1
    assert [a["text"] for a in d["atoms"]] == ["g", "hand", "r"]
    assert [a["actionable"] for a in d["atoms"]] == [True, False, True]
    assert d["states"][0]["initial"] is True
    assert sum(s["final"] for s in d["states"]) == 1
    assert all(isinstance(e["guard"], str) and e["table"].startswith("0x") for e in d["edges"])


def _edit(path: list[Any], value: Any) -> Callable[[dict[str, Any]], None]:
    def apply(d: dict[str, Any]) -> None:
        node = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return apply


def _drop_edge(d: dict[str, Any]) -> None:
    d["edges"].pop(1)


def _overlap(d: dict[str, Any]) -> None:
    e = d["edges"][0]
    e["table"] = hex(int(e["table"], 16) | int(d["edges"][1]["table"], 16))


def _dnf_mismatch(d: dict[str, Any]) -> None:
    d["edges"][0]["dnf"] = [[[0, True]]]


def _unflag_final(d: dict[str, Any]) -> None:
    (state,) = [s for s in d["states"] if s["final"]]
    state["final"] = False


def _duplicate_edge(d: dict[str, Any]) -> None:
    d["edges"].append(copy.deepcopy(d["edges"][0]))


CASES: list[tuple[str, Callable[[dict[str, Any]], None], str]] = [
    ("schema", _edit(["schema_version"], 2), "schema_version"),
    ("kind", _edit(["kind"], "dfa"), "kind"),
    ("unknown key", _edit(["extra"], 1), "unknown keys"),
    ("n_states type", _edit(["n_states"], "4"), "n_states"),
    ("initial", _edit(["initial"], 2), "initial"),
    ("edge dst range", _edit(["edges", 0, "dst"], 99), "dst"),
    ("edge table type", _edit(["edges", 0, "table"], 5), "hex"),
    ("table bits", _edit(["edges", 0, "table"], hex(1 << 64)), "beyond"),
    ("literal atom", _edit(["edges", 0, "dnf"], [[[7, True]]]), "literal atom"),
    ("literal sign", _edit(["edges", 0, "dnf"], [[[0, 1]]]), "sign"),
    ("incomplete", _drop_edge, "not complete"),
    ("overlap", _overlap, "overlaps|DNF"),
    ("dnf mismatch", _dnf_mismatch, "DNF is not"),
    ("duplicate edge", _duplicate_edge, "two edges"),
    ("final flag", _unflag_final, "final"),
    ("trap flag", _edit(["states", 0, "trap"], True), "trap"),
    ("state ids", _edit(["states", 0, "id"], 3), "ids"),
    ("atoms", _edit(["atoms", 0, "text"], "gg"), "atoms"),
    ("actionable", _edit(["atoms", 1, "actionable"], True), "atoms"),
    ("spec", _edit(["spec"], "F unknown_pred"), "spec does not parse"),
    ("signature", _edit(["signature", "dim"], -1), "bad signature"),
]


@pytest.mark.parametrize(("name", "edit", "message"), CASES, ids=[c[0] for c in CASES])
def test_malformed_documents_are_refused(
    name: str, edit: Callable[[dict[str, Any]], None], message: str
) -> None:
    d = doc()
    edit(d)
    with pytest.raises(AutomatonError, match=message):
        FSPA.from_json(d)


def test_not_a_document() -> None:
    with pytest.raises(AutomatonError, match="JSON object"):
        FSPA.from_json([1, 2])


def test_signature_mismatch() -> None:
    other = StateSignature.build(2, {"x": 0, "y": 1}, {"r": "x > 4", "g": "y > 5", "hand": "y < 1"})
    with pytest.raises(AutomatonError, match="different state signature"):
        FSPA.from_json(doc(), other)


def test_dot_has_readable_guards() -> None:
    dot = to_fspa(parse("F r & F g", SIG), SIG).to_dot()
    assert dot.startswith("digraph FSPA {")
    assert 'label="g & !r"' in dot
    assert "doublecircle" in dot
    assert dot.count("->") == 1 + 9  # start arrow + edges


def test_the_given_signature_is_used_for_its_own_document_in_any_key_order() -> None:
    d = doc()
    d["signature"] = json.loads(json.dumps(SIG.to_dict(), sort_keys=True))
    assert FSPA.from_json(d, SIG).signature is SIG
    assert FSPA.from_json(d, SIG).to_json() == FSPA.from_json(doc()).to_json()


def test_a_signature_document_equal_only_in_python_is_read_and_refused() -> None:
    d = doc()
    name = next(iter(d["signature"]["predicates"]))
    d["signature"]["predicates"][name]["actionable"] = 1  # == True in Python, not in JSON
    with pytest.raises(AutomatonError, match="bad signature"):
        FSPA.from_json(d, SIG)
