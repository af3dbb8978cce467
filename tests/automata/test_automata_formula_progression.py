"""Formula progression on the AST against the finite-trace semantics, and the residual formulas
of FSPA states against the automaton's residuals (skillbank's and Spot's)."""

from __future__ import annotations

import random
from collections import deque
from typing import Any

import numpy as np
import pytest
from automata_reference import SpotDFA, abcd_signature, languages_equal, random_formula, spot_text
from hypothesis import given, settings
from hypothesis import strategies as st

from skillbank.automata import to_fspa
from skillbank.automata.language import Language, language_of
from skillbank.automata.progression import (
    accepts_last,
    progress,
    progress_word,
    residual_fingerprint_of_formula,
    residual_formulas,
    simplify,
    valuation_of,
)
from skillbank.automata.residual import residual, residual_fingerprint, residual_fingerprints
from skillbank.automata.translate import DFACore
from skillbank.errors import AutomatonError
from skillbank.spec import ast, parse
from skillbank.spec.semantics import satisfies

SIG: Any = abcd_signature()
ABC = ("a", "b", "c")
FAST = settings(max_examples=120, deadline=None)


def formulas(names: tuple[str, ...]) -> st.SearchStrategy[ast.Formula]:
    """Formulas over the named predicates with every operator (and the constants)."""
    leaves: st.SearchStrategy[ast.Formula] = st.one_of(
        st.sampled_from([ast.Atom(n) for n in names]),
        st.sampled_from([ast.TrueF(), ast.FalseF()]),
    )
    unary = st.sampled_from([ast.Not, ast.Next, ast.Eventually, ast.Always])
    binary = st.sampled_from([ast.And, ast.Or, ast.Implies, ast.Until, ast.Then])

    def extend(children: st.SearchStrategy[ast.Formula]) -> st.SearchStrategy[ast.Formula]:
        return st.one_of(
            st.builds(lambda op, f: op(f), unary, children),
            st.builds(lambda op, f, g: op(f, g), binary, children, children),
        )

    return st.recursive(leaves, extend, max_leaves=6)


specs = st.integers(2, 3).flatmap(lambda n: formulas(ABC[:n]))
words = st.lists(st.integers(0, 7), min_size=1, max_size=6)


def trajectory(word: list[int]) -> np.ndarray:
    """A state per valuation of (a, b, c): ``x_i = 1`` where the predicate holds, else -1."""
    return np.array([[1.0 if (v >> i) & 1 else -1.0 for i in range(3)] + [-1.0] for v in word])


def truth(f: ast.Formula, word: list[int]) -> bool:
    return bool(satisfies(f, SIG, trajectory(word)))


def val(v: int) -> dict[str, bool]:
    return valuation_of(ABC, v)


@FAST
@given(specs, st.integers(0, 7), words)
def test_progression_keeps_what_the_rest_must_satisfy(
    f: ast.Formula, v: int, rest: list[int]
) -> None:
    assert truth(progress(f, val(v)), rest) == truth(f, [v, *rest])


@FAST
@given(specs, st.integers(0, 7))
def test_acceptance_is_the_one_state_trajectory(f: ast.Formula, v: int) -> None:
    assert accepts_last(f, val(v)) == truth(f, [v])


@FAST
@given(specs, words)
def test_simplification_keeps_the_meaning(f: ast.Formula, word: list[int]) -> None:
    assert truth(simplify(f), word) == truth(f, word)


@FAST
@given(specs, words)
def test_progressing_a_word_gives_its_acceptance(f: ast.Formula, word: list[int]) -> None:
    rest, accepted = progress_word(f, [val(v) for v in word])
    assert accepted == truth(f, word)
    fspa = to_fspa(f, SIG)
    q = 0
    for v in word:
        q = int(fspa.next_table[q, sum(1 << i for i, a in enumerate(fspa.atoms) if val(v)[a])])
    assert residual_fingerprint_of_formula(rest, bool(accepted), SIG) == residual_fingerprint(
        language_of(fspa), q
    )


@FAST
@given(specs)
def test_every_state_residual_fingerprint_from_its_formula(f: ast.Formula) -> None:
    fspa = to_fspa(f, SIG)
    expected = residual_fingerprints(language_of(fspa))
    found = residual_formulas(f, SIG)
    assert len(found) == fspa.n_states
    for q, (formula, accepting) in enumerate(found):
        assert accepting == fspa.is_accepting(q)
        assert residual_fingerprint_of_formula(formula, accepting, SIG) == expected[q]


def test_states_with_different_residuals_get_different_fingerprints() -> None:
    f = parse("F(a & F(b & F c))", SIG)
    found = residual_formulas(f, SIG)
    prints = {residual_fingerprint_of_formula(g, acc, SIG) for g, acc in found}
    assert len(prints) == to_fspa(f, SIG).n_states == 4


def test_the_state_after_r_of_a_sequence_is_the_start_of_its_tail() -> None:
    # F(a & F b) after a state with a (and not b) must still see b: its residual is F b's,
    # and both are non-accepting (F b's start is re-entered, so its flag is decided: False)
    seq = residual_formulas(parse("F(a & F b)", SIG), SIG)
    tail = language_of(to_fspa(parse("F b", SIG), SIG))
    after_a = [
        (g, acc)
        for g, acc in seq
        if residual_fingerprint_of_formula(g, acc, SIG) == residual_fingerprint(tail, 0)
    ]
    assert len(after_a) == 1
    assert after_a[0][1] is False


def test_an_accepting_and_a_rejecting_state_alike_afterwards_differ() -> None:
    g = parse("G a", SIG)
    assert residual_fingerprint_of_formula(g, True, SIG) != residual_fingerprint_of_formula(
        g, False, SIG
    )


def test_a_valuation_must_decide_every_atom() -> None:
    with pytest.raises(AutomatonError, match="'b'"):
        progress(parse("a & F b", SIG), {"a": True})
    with pytest.raises(AutomatonError, match="'b'"):
        accepts_last(parse("a U b", SIG), {"a": True})


def _distinct_progressions(f: ast.Formula, atoms: tuple[str, ...]) -> int:
    seen = {simplify(f)}
    queue = deque(seen)
    while queue:
        g = queue.popleft()
        for v in range(1 << len(atoms)):
            h = progress(g, valuation_of(atoms, v))
            if h not in seen:
                seen.add(h)
                queue.append(h)
                assert len(seen) < 200, f"progression of {f} does not close: {h}"
    return len(seen)


@pytest.mark.parametrize(
    "text",
    [
        "F(a & F(b & F c))",
        "(c -> F a) U b",
        "G(!c) & F a",
        "G(a -> X b)",
        "G F a",
        "F G a",
        "a U (b U c)",
        "a T (b T c)",
        "G(a -> F b) & F c",
        "X X a | F(b & X c)",
    ],
)
def test_progression_along_every_word_meets_finitely_many_formulas(text: str) -> None:
    f = parse(text, SIG)
    count = _distinct_progressions(f, ABC)
    assert count >= to_fspa(f, SIG).n_states  # every state has at least one formula


# -- against Spot ------------------------------------------------------------------------------


def _core_from(lang: Language) -> DFACore:
    transitions = []
    for row in lang.next.tolist():
        tables: dict[int, int] = {}
        for v, dst in enumerate(row):
            tables[dst] = tables.get(dst, 0) | (1 << v)
        transitions.append(tuple(sorted(tables.items())))
    accepting = frozenset(int(q) for q in np.flatnonzero(lang.accepting))
    return DFACore(len(lang.atoms), tuple(transitions), accepting)


def _spot_reads(ref: SpotDFA, word: list[int]) -> bool:
    states = frozenset({ref.initial})
    for v in word:
        states = frozenset().union(*(ref.succ[s][v] for s in states))
    return any(s in ref.accepting for s in states)


def _shortest_words(lang: Language) -> dict[int, list[int]]:
    words: dict[int, list[int]] = {0: []}
    queue = deque([0])
    while queue:
        p = queue.popleft()
        for v, q in enumerate(lang.next[p].tolist()):
            if q not in words:
                words[q] = [*words[p], v]
                queue.append(q)
    return words


def test_progressed_formulas_have_the_residual_languages_spot_gives() -> None:
    rng = random.Random(20261223)
    states = 0
    for _ in range(60):
        f = random_formula(rng, rng.randint(1, 3), ABC)
        fspa = to_fspa(f, SIG)
        lang = language_of(fspa)
        spec_ref = SpotDFA(f, fspa.atoms)
        reach = _shortest_words(lang)
        for q, (g, accepting) in enumerate(residual_formulas(f, SIG)):
            # Spot's automaton of the progressed formula against the spec's started at q
            equal, word = languages_equal(_core_from(residual(lang, q)), SpotDFA(g, fspa.atoms))
            assert equal, f"{spot_text(f)} at {q}: {spot_text(g)} differs on {word}"
            if q != 0:
                assert accepting == _spot_reads(spec_ref, reach[q])
            states += 1
    assert states > 150


def test_the_spot_check_tells_residuals_apart() -> None:
    # the comparison can fail: F(a & F b) started after a is not F(a & F b) itself
    lang = language_of(to_fspa(parse("F(a & F b)", SIG), SIG))
    after_a = int(lang.next[0, 1])
    equal, word = languages_equal(
        _core_from(residual(lang, after_a)), SpotDFA(parse("F(a & F b)", SIG), lang.atoms)
    )
    assert not equal
    assert word is not None
