"""The one acceptance tree: its JSON form, its text form and the runtime reading it."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skillbank.acceptance import Acceptance
from skillbank.bounds import MAX_NESTING_DEPTH
from skillbank.compose.query import parse_query
from skillbank.errors import ArtifactError, AutomatonError
from skillbank.runtime.automaton import ProductTracker

_TREES = st.recursive(
    st.integers(0, 5).map(Acceptance.var),
    lambda kids: st.tuples(
        st.sampled_from(["and", "or"]), st.lists(kids, min_size=2, max_size=3)
    ).map(lambda t: Acceptance(t[0], children=tuple(t[1]))),
    max_leaves=8,
)


@settings(max_examples=200, deadline=None)
@given(acc=_TREES)
def test_json_and_text_forms_round_trip(acc: Acceptance) -> None:
    assert Acceptance.from_json(acc.to_json()) == acc
    reparsed = Acceptance.parse(acc.format())
    for mask in range(1 << 6):
        assert reparsed.evaluate_mask(mask) == acc.evaluate_mask(mask)


def test_the_query_builds_the_tree_without_text() -> None:
    acc = parse_query("traverse & (interrupt | reach@3) & traverse").acceptance()
    assert acc == Acceptance.tree(("&", 0, ("|", 1, 2), 0))
    assert acc.to_json() == ["&", 0, ["|", 1, 2], 0]
    assert acc.format(lambda i: f"({'abc'[i]})") == "((a) & ((b) | (c)) & (a))"


@pytest.mark.parametrize(
    "doc",
    [True, -1, "0", ["&", 0], ["^", 0, 1], ["&", 0, "1"], [0, 1], {"op": "and"}, None, 1.0],
)
def test_malformed_stored_trees_are_refused(doc: object) -> None:
    with pytest.raises(AutomatonError):
        Acceptance.from_json(doc)


def test_stored_trees_nest_at_most_the_common_bound() -> None:
    doc: object = 0
    for _ in range(MAX_NESTING_DEPTH):
        doc = ["&", doc, 1]
    assert Acceptance.from_json(doc).indices() == {0, 1}
    with pytest.raises(AutomatonError, match="nests more than"):
        Acceptance.from_json(["|", doc, 2])


def test_the_runtime_refuses_a_tree_naming_a_missing_component() -> None:
    with pytest.raises(ArtifactError, match="acceptance of the policy"):
        ProductTracker([], ["&", 0, 1])
    with pytest.raises(ArtifactError, match="malformed acceptance tree"):
        ProductTracker([], ["&", 0])
