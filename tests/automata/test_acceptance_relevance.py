"""One relevance rule for the automata and the downloaded runtime, checked against each other."""

from __future__ import annotations

import itertools

import pytest

from skillbank.acceptance import Acceptance
from skillbank.relevance import MAX_EXACT_RELEVANCE, relevant_components

FORMULAS = ["0 & 1", "0 | 1", "0 & (1 | 2)", "(0 | 1) & (2 | 3)", "0 | (1 & 2) | 3"]


def runtime_tree(acc: Acceptance) -> object:
    """The policy file's form of an acceptance formula: an int, or ["&" | "|", child, ...]."""
    if acc.op == "var":
        return acc.index
    return ["&" if acc.op == "and" else "|", *(runtime_tree(c) for c in acc.children)]


@pytest.mark.parametrize("text", FORMULAS)
def test_the_runtime_and_the_automata_name_the_same_relevant_components(text: str) -> None:
    acc = Acceptance.parse(text)
    n = max(acc.indices()) + 1
    tree = runtime_tree(acc)
    assert acc.to_json() == tree
    for outcomes in itertools.product(("undecided", "final", "trap"), repeat=n):
        done = [o == "final" for o in outcomes]
        failed = [o == "trap" for o in outcomes]
        undecided = [i for i, o in enumerate(outcomes) if o == "undecided"]
        final_mask = sum(1 << i for i in range(n) if done[i])
        trap_mask = sum(1 << i for i in range(n) if failed[i])

        def accepts(mask: int, final_mask: int = final_mask) -> bool:
            return acc.evaluate([bool(((final_mask | mask) >> i) & 1) for i in range(n)])

        expected = relevant_components(undecided, accepts)
        assert acc.relevant(n, final_mask, trap_mask) == expected, (text, outcomes)
        # the definition itself: i is relevant iff flipping it changes the value somewhere
        brute = tuple(
            i
            for i in undecided
            if any(
                accepts(m) != accepts(m | (1 << i))
                for m in range(1 << n)
                if all(not (m >> j) & 1 or j in undecided for j in range(n))
            )
        )
        assert expected == brute, (text, outcomes)
        status = Acceptance.from_json(tree).status(n, final_mask, trap_mask)
        if not status.terminal:
            assert status.relevant == expected, (text, outcomes)


def test_beyond_the_bound_every_undecided_component_counts() -> None:
    undecided = list(range(MAX_EXACT_RELEVANCE + 1))
    assert relevant_components(undecided, lambda mask: bool(mask & 1)) == tuple(undecided)
    few = list(range(3))
    assert relevant_components(few, lambda mask: bool(mask & 1)) == (0,)
