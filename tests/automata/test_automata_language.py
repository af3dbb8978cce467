"""Language fingerprints, equivalence and inclusion against Spot, on random formulas."""

from __future__ import annotations

import random
from typing import Any

import pytest
import spot
from automata_reference import abcd_signature, random_formula, spot_text

from skillbank import budget
from skillbank.automata import Acceptance, product, to_fspa
from skillbank.automata.language import (
    Language,
    canonical,
    equivalent,
    fingerprint,
    fingerprint_of,
    fingerprint_of_document,
    includes,
    language_of,
    language_of_document,
    language_of_product,
    relevant_atoms,
)
from skillbank.errors import WorkLimitError
from skillbank.spec import ast, parse

SIG: Any = abcd_signature()


def _lang(text_or_formula: str | ast.Formula) -> Language:
    formula = parse(text_or_formula, SIG) if isinstance(text_or_formula, str) else text_or_formula
    return language_of(to_fspa(formula, SIG))


def _spot(f: ast.Formula) -> Any:
    return spot.from_ltlf(spot_text(f))


def _spot_subset(a: Any, b: Any) -> bool:
    return bool(spot.translate(spot.formula.And([a, spot.formula.Not(b)])).is_empty())


def _random(seed: int, n: int, atoms: tuple[str, ...], depth: int) -> list[ast.Formula]:
    rng = random.Random(seed)
    return [random_formula(rng, rng.randint(1, depth), atoms) for _ in range(n)]


@pytest.mark.parametrize(
    ("left", "right"),
    [
        ("F a & F b", "F b & F a"),
        ("!(G !a)", "F a"),
        ("F(a & F b) | F(b & F a)", "F a & F b"),
        ("a T b", "F(a & X F b)"),
        ("F a | (b & !b)", "F a"),
        ("G a", "!F !a"),
        ("a U b", "(a U b) & (F b)"),
    ],
)
def test_equivalent_rewrites_share_a_fingerprint(left: str, right: str) -> None:
    a, b = _lang(left), _lang(right)
    assert fingerprint(a) == fingerprint(b)
    assert equivalent(a, b).holds and includes(a, b).holds and includes(b, a).holds


@pytest.mark.parametrize(
    ("left", "right"),
    [("F a", "F b"), ("F a & F b", "F(a & F b)"), ("G a", "a"), ("X a", "a"), ("F a", "G a")],
)
def test_inequivalent_formulas_differ(left: str, right: str) -> None:
    a, b = _lang(left), _lang(right)
    assert fingerprint(a) != fingerprint(b)
    result = equivalent(a, b)
    assert not result.holds and result.counterexample is not None
    # the counterexample is a word exactly one of them accepts
    word = result.counterexample
    words = {
        lang.atoms: [
            sum(1 << lang.atoms.index(t) for t in _true(v, result.atoms) if t in lang.atoms)
            for v in word
        ]
        for lang in (a, b)
    }
    assert a.accepts(words[a.atoms]) != b.accepts(words[b.atoms])


def _true(v: int, atoms: tuple[str, ...]) -> list[str]:
    return [t for i, t in enumerate(atoms) if (v >> i) & 1]


def test_fingerprints_equal_iff_spot_says_the_languages_are_equal() -> None:
    formulas = _random(20261215, 60, ("a", "b"), 3)
    langs = [_lang(f) for f in formulas]
    prints = [fingerprint(lang) for lang in langs]
    refs = [_spot(f) for f in formulas]
    equal_pairs = 0
    for i in range(len(formulas)):
        for j in range(i + 1, len(formulas)):
            same = bool(spot.are_equivalent(refs[i], refs[j]))
            equal_pairs += same
            assert (prints[i] == prints[j]) == same, (
                f"{spot_text(formulas[i])} vs {spot_text(formulas[j])}: Spot says "
                f"{'equal' if same else 'different'}"
            )
            assert equivalent(langs[i], langs[j]).holds == same
    assert equal_pairs >= 20  # the sample has equal languages written differently


def test_inclusion_agrees_with_spot() -> None:
    formulas = _random(7, 36, ("a", "b", "c"), 3)
    langs = [_lang(f) for f in formulas]
    refs = [_spot(f) for f in formulas]
    included = 0
    for i in range(len(formulas)):
        for j in range(len(formulas)):
            if i == j:
                continue
            expected = _spot_subset(refs[i], refs[j])
            included += expected
            got = includes(langs[i], langs[j])
            assert got.holds == expected, f"{spot_text(formulas[i])} <= {spot_text(formulas[j])}"
            if not got.holds:
                assert got.counterexample is not None
    assert included >= 30


def test_fingerprint_ignores_atoms_that_do_not_matter_and_atom_order() -> None:
    assert relevant_atoms(_lang("F a | (G b & !G b)")) == ("a",)
    assert fingerprint(_lang("F(a | (c & !c))")) == fingerprint(_lang("F a"))
    # renaming does change the language
    assert fingerprint(_lang("F a & G !b")) != fingerprint(_lang("F b & G !a"))
    assert canonical(_lang("F a & F b")).n_states == 4


def test_the_stored_document_gives_the_same_language() -> None:
    fspa = to_fspa(parse("(a -> F b) U c", SIG), SIG)
    assert fingerprint_of_document(fspa.to_json()) == fingerprint_of(fspa)
    doc_lang = language_of_document(fspa.to_json())
    assert equivalent(doc_lang, language_of(fspa)).holds


def test_products_have_the_boolean_combination_of_the_languages() -> None:
    formulas = _random(99, 24, ("a", "b", "c"), 2)
    rng = random.Random(5)
    for _ in range(30):
        f, g = rng.sample(formulas, 2)
        op = rng.choice(["&", "|"])
        combined: ast.Formula = ast.And(f, g) if op == "&" else ast.Or(f, g)
        prod_lang = language_of_product(
            [to_fspa(f, SIG), to_fspa(g, SIG)], Acceptance.parse(f"0 {op} 1")
        )
        ref = _spot(combined)
        assert fingerprint(prod_lang) == fingerprint(_lang(combined)), spot_text(combined)
        assert bool(spot.are_equivalent(ref, _spot(combined)))
        assert equivalent(prod_lang, _lang(combined)).holds


def test_language_of_product_matches_the_product_automaton() -> None:
    fspas = [to_fspa(parse(t, SIG), SIG) for t in ("F a & F b", "F c", "G !d")]
    acc = Acceptance.tree(("&", ("|", 0, 1), 2))
    lang = language_of_product(fspas, acc)
    prod = product(fspas, acc)
    rng = random.Random(3)
    for _ in range(300):
        word = [rng.randrange(16) for _ in range(rng.randint(1, 6))]
        q = 0
        for v in word:
            q = _product_step(prod, q, v)
        assert lang.accepts(word) == prod.is_accepting(q)


def _product_step(prod: Any, q: int, v: int) -> int:
    for dst, table in prod.successor_tables(q).items():
        if (table >> v) & 1:
            return int(dst)
    raise AssertionError("incomplete product")


def test_searches_are_bounded_by_the_work_budget() -> None:
    a, b = _lang("F(a & X(b & X c))"), _lang("F(a & X(b & X d))")
    limits = budget.WorkLimits(product_states=3)
    with budget.within(limits, None, "comparing", "X"), pytest.raises(WorkLimitError):
        equivalent(a, b)
