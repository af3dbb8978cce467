"""Truth tables and minimal DNFs of guards."""

from __future__ import annotations

import itertools
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from skillbank.automata.guards import (
    atom_table,
    cube_table,
    dnf_table,
    format_dnf,
    full_table,
    minimal_dnf,
    support,
)


def _cost(clauses: tuple[tuple[tuple[int, bool], ...], ...]) -> tuple[int, int]:
    return (len(clauses), sum(len(c) for c in clauses))


def test_atom_tables_follow_the_valuation_bits() -> None:
    for n in range(1, 5):
        for atom in range(n):
            table = atom_table(atom, n)
            for v in range(1 << n):
                assert bool((table >> v) & 1) == bool((v >> atom) & 1)


@settings(max_examples=300, deadline=None)
@given(
    st.integers(1, 5).flatmap(lambda n: st.tuples(st.just(n), st.integers(0, (1 << (1 << n)) - 1)))
)
def test_minimal_dnf_is_the_function_of_its_table(case: tuple[int, int]) -> None:
    n, table = case
    clauses = minimal_dnf(table, n)
    assert dnf_table(clauses, n) == table
    used = {a for clause in clauses for a, _ in clause}
    assert used <= set(support(table, n))


def test_minimal_dnf_is_minimal_against_brute_force() -> None:
    n = 3
    full = full_table(n)
    cubes = []
    for signs in itertools.product((None, True, False), repeat=n):
        lits = tuple((a, s) for a, s in enumerate(signs) if s is not None)
        cubes.append((lits, cube_table(lits, n)))
    rng = random.Random(3)
    for table in rng.sample(range(full + 1), 60):
        implicants = [c for c in cubes if c[1] & ~table == 0]
        best = None
        for k in range(0, 5):
            for combo in itertools.combinations(implicants, k):
                got = 0
                for _, t in combo:
                    got |= t
                if got == table:
                    cost = (k, sum(len(c[0]) for c in combo))
                    best = cost if best is None or cost < best else best
            if best is not None:
                break
        assert best is not None
        assert _cost(minimal_dnf(table, n)) == best, hex(table)


def test_guard_text_is_readable() -> None:
    atoms = ("g", "x < 3")
    assert format_dnf((), atoms) == "false"
    assert format_dnf(((),), atoms) == "true"
    assert format_dnf((((0, True), (1, False)),), atoms) == "g & !(x < 3)"
    assert format_dnf((((0, True),), ((1, True),)), atoms) == "g | (x < 3)"
    # a xor b needs two clauses of two literals
    xor = atom_table(0, 2) ^ atom_table(1, 2)
    assert _cost(minimal_dnf(xor, 2)) == (2, 4)
