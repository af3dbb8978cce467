"""Residual languages and the product-to-spec state map, on random specs."""

from __future__ import annotations

import random
from typing import Any

import pytest
from automata_reference import abcd_signature, random_formula

from skillbank.automata import Acceptance, product, to_fspa
from skillbank.automata.language import equivalent, language_of
from skillbank.automata.residual import (
    product_language,
    residual,
    residual_fingerprint,
    residual_fingerprints,
    state_map,
)
from skillbank.errors import AutomatonError
from skillbank.spec import ast, parse

SIG: Any = abcd_signature()


def _pairs(seed: int, n: int) -> list[tuple[ast.Formula, ast.Formula, str]]:
    rng = random.Random(seed)
    formulas = [random_formula(rng, rng.randint(1, 3), ("a", "b", "c")) for _ in range(3 * n)]
    return [(*rng.sample(formulas, 2), rng.choice(["&", "|"])) for _ in range(n)]  # type: ignore[misc]


def _reentered(lang: Any) -> bool:
    return bool((lang.next == 0).any())


def _step(lang: Any, q: int, v: int, atoms: tuple[str, ...]) -> int:
    # valuation v over `atoms` read by `lang` over its own atoms
    own = sum(1 << k for k, atom in enumerate(lang.atoms) if (v >> atoms.index(atom)) & 1)
    return int(lang.next[q, own])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_map_pairs_states_of_equal_residuals_and_follows_every_word(seed: int) -> None:
    rng = random.Random(100 + seed)
    for f, g, op in _pairs(seed, 12):
        prod = product([to_fspa(f, SIG), to_fspa(g, SIG)], Acceptance.parse(f"0 {op} 1"))
        spec = to_fspa(ast.And(f, g) if op == "&" else ast.Or(f, g), SIG)
        source, target = product_language(prod), language_of(spec)
        mapping = state_map(source, target)
        assert mapping[0] == 0
        reached = [p for p in range(source.n_states) if mapping[p] >= 0]
        assert reached, "the start is always mapped"
        for p in reached:
            t = int(mapping[p])
            assert equivalent(residual(source, p), residual(target, t)).holds
            if p != 0 or _reentered(source):
                # the starts' acceptance is never asked about unless a word leads back there
                assert residual_fingerprint(source, p) == residual_fingerprint(target, t)
        union = tuple(sorted(set(source.atoms) | set(target.atoms)))
        for _ in range(40):
            p = t = 0
            for _ in range(rng.randint(1, 8)):
                v = rng.randrange(1 << len(union))
                p, t = _step(source, p, v, union), _step(target, t, v, union)
                assert mapping[p] == t  # the spec's automaton is minimal: the state itself


def test_the_map_matches_the_product_state_numbering() -> None:
    fspas = [to_fspa(parse(t, SIG), SIG) for t in ("F(a & F b)", "!c U d")]
    prod = product(fspas, Acceptance.parse("0 & 1"))
    lang = product_language(prod)
    spec = to_fspa(parse("F(a & F b) & (!c U d)", SIG), SIG)
    mapping = state_map(lang, language_of(spec))
    state = {"a": 0.0, "b": 0.0, "c": 0.0, "d": 0.0}
    rng = random.Random(7)
    for _ in range(200):
        p, t = prod.initial, spec.initial
        for _ in range(rng.randint(1, 6)):
            values = [rng.choice([-1.0, 1.0]) for _ in state]
            p, t = prod.step(p, values), spec.step(t, values)
            assert mapping[p] == t


def test_acceptance_is_part_of_a_residual() -> None:
    # "F a": after a the rest is "true" and accepts; before a the state does not accept, and
    # a state accepting every continuation but itself rejecting differs from one accepting
    lang = language_of(to_fspa(parse("F a", SIG), SIG))
    prints = residual_fingerprints(lang)
    assert len(set(prints)) == lang.n_states
    x_lang = language_of(to_fspa(parse("X true", SIG), SIG))  # rejects the one-step word
    after = [q for q in range(x_lang.n_states) if x_lang.accepting[q]]
    before = [q for q in range(x_lang.n_states) if not x_lang.accepting[q] and q != 0]
    for q in after:
        for r in before:
            assert residual_fingerprint(x_lang, q) != residual_fingerprint(x_lang, r)


def test_languages_that_differ_are_refused_with_a_word() -> None:
    a = language_of(to_fspa(parse("F a & F b", SIG), SIG))
    b = language_of(to_fspa(parse("F a | F b", SIG), SIG))
    with pytest.raises(AutomatonError, match="the languages differ: after the valuations"):
        state_map(a, b)
