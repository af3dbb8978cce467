"""skillbank's translation against Spot's, on random formulas with every operator."""

from __future__ import annotations

import random

import pytest
from automata_reference import ATOMS, SpotDFA, languages_equal, random_formula, spot_text

from skillbank.automata.translate import translate
from skillbank.spec import ast

N_FORMULAS = 320


def _used_atoms(f: ast.Formula) -> tuple[str, ...]:
    names: set[str] = set()
    stack = [f]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Atom):
            names.add(node.name)
        for child in ("operand", "left", "right"):
            if hasattr(node, child):
                stack.append(getattr(node, child))
    return tuple(sorted(names))


def _formulas() -> list[ast.Formula]:
    rng = random.Random(20240601)
    return [random_formula(rng, rng.randint(1, 4), ATOMS) for _ in range(N_FORMULAS)]


def test_random_formulas_match_spot_language_and_size() -> None:
    operators_seen: set[type] = set()
    for f in _formulas():
        atoms = _used_atoms(f)
        core = translate(f, atoms)
        ref = SpotDFA(f, atoms)
        equal, word = languages_equal(core, ref)
        assert equal, f"{spot_text(f)}: languages differ on word {word}"
        assert core.n_states <= ref.n_states, (
            f"{spot_text(f)}: {core.n_states} states, Spot has {ref.n_states}"
        )
        stack = [f]
        while stack:
            node = stack.pop()
            operators_seen.add(type(node))
            for child in ("operand", "left", "right"):
                if hasattr(node, child):
                    stack.append(getattr(node, child))
    expected = {ast.Not, ast.And, ast.Or, ast.Implies, ast.Next, ast.Eventually, ast.Always}
    expected |= {ast.Until, ast.Then, ast.Atom}
    assert expected <= operators_seen


def test_comparison_detects_a_wrong_automaton() -> None:
    # The checker itself must be able to fail: F a against G a differ on the word [!a, a].
    f_auto = translate(ast.Eventually(ast.Atom("a")), ("a",))
    ref = SpotDFA(ast.Always(ast.Atom("a")), ("a",))
    equal, word = languages_equal(f_auto, ref)
    assert not equal
    assert word is not None


@pytest.mark.parametrize(
    ("text_formula", "expected"),
    [
        (ast.Next(ast.Atom("a")), 4),  # start, "a next", final, trap
        (ast.Always(ast.Atom("a")), 2),  # the start's flag is free: merged with "all a so far"
        (ast.Until(ast.Atom("a"), ast.Atom("b")), 3),
    ],
)
def test_small_automata_sizes(text_formula: ast.Formula, expected: int) -> None:
    core = translate(text_formula, _used_atoms(text_formula))
    assert core.n_states == expected
