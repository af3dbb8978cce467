"""Edge guards: exact truth tables over the atoms, and minimal DNFs for robustness.

A *valuation* is an int whose bit ``i`` is the truth value of atom ``i``. A guard over ``n``
atoms is decided exactly by its truth table, an int with bit ``v`` set iff the guard holds under
valuation ``v`` (``2**n`` bits). Robustness needs a formula, not a table: each guard also keeps
a minimal disjunctive normal form (fewest clauses, then fewest literals), found by
Quine-McCluskey prime implicants and an exact cover (greedy beyond a size bound).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

#: A literal (atom index, positive); a clause is a conjunction, a DNF a disjunction of clauses.
Literal = tuple[int, bool]
Clause = tuple[Literal, ...]
DNFClauses = tuple[Clause, ...]

_EXACT_COVER_LIMIT = 24  # primes beyond which the cover is greedy (never reached in practice)


@lru_cache(maxsize=64)
def full_table(n_atoms: int) -> int:
    """The truth table of ``true`` over ``n_atoms`` atoms."""
    return (1 << (1 << n_atoms)) - 1


@lru_cache(maxsize=1024)
def atom_table(atom: int, n_atoms: int) -> int:
    """The truth table of atom ``atom``: bits ``v`` with bit ``atom`` of ``v`` set."""
    block = ((1 << (1 << atom)) - 1) << (1 << atom)  # 2^atom zeros then 2^atom ones
    period = 1 << (atom + 1)
    table = 0
    for start in range(0, 1 << n_atoms, period):
        table |= block << start
    return table


def cube_table(literals: Sequence[Literal], n_atoms: int) -> int:
    """Truth table of a conjunction of literals (``true`` for the empty clause)."""
    table = full_table(n_atoms)
    for atom, positive in literals:
        lit = atom_table(atom, n_atoms)
        table &= lit if positive else ~lit
    return table & full_table(n_atoms)


def dnf_table(clauses: Sequence[Clause], n_atoms: int) -> int:
    """Truth table of a DNF (``false`` for no clause)."""
    table = 0
    for clause in clauses:
        table |= cube_table(clause, n_atoms)
    return table


def support(table: int, n_atoms: int) -> tuple[int, ...]:
    """The atoms the function really depends on: f|x_i=1 differs from f|x_i=0."""
    found = []
    for atom in range(n_atoms):
        lit = atom_table(atom, n_atoms)
        if (table & lit) >> (1 << atom) != table & ~lit & full_table(n_atoms):
            found.append(atom)
    return tuple(found)


def minimal_dnf(table: int, n_atoms: int) -> DNFClauses:
    """A minimal DNF of the function with this truth table.

    Minimal means the fewest clauses, ties broken by the fewest literals; the function is first
    projected on its support so the search runs over the atoms that matter only.
    """
    table &= full_table(n_atoms)
    if table == 0:
        return ()
    if table == full_table(n_atoms):
        return ((),)
    atoms = support(table, n_atoms)
    k = len(atoms)
    minterms = []
    for local in range(1 << k):
        v = 0
        for j, atom in enumerate(atoms):
            if (local >> j) & 1:
                v |= 1 << atom
        if (table >> v) & 1:
            minterms.append(local)
    cover = _minimal_cover(_prime_implicants(minterms, k), minterms)
    clauses = []
    for value, care in cover:
        clause = tuple((atoms[j], bool((value >> j) & 1)) for j in range(k) if (care >> j) & 1)
        clauses.append(clause)
    return tuple(sorted(clauses, key=_clause_key))


def _clause_key(clause: Clause) -> tuple[int, tuple[tuple[int, int], ...]]:
    return (len(clause), tuple((a, 0 if p else 1) for a, p in clause))


def _prime_implicants(minterms: list[int], k: int) -> list[tuple[int, int]]:
    """Quine-McCluskey: implicants as (value, care mask), merged until none merges."""
    full = (1 << k) - 1
    current = {(m, full) for m in minterms}
    primes: set[tuple[int, int]] = set()
    while current:
        merged: set[tuple[int, int]] = set()
        used: set[tuple[int, int]] = set()
        by_care: dict[int, set[int]] = {}
        for value, care in current:
            by_care.setdefault(care, set()).add(value)
        for care, values in by_care.items():
            for value in values:
                for j in range(k):
                    bit = 1 << j
                    if care & bit and not value & bit and (value | bit) in values:
                        merged.add((value, care & ~bit))
                        used.add((value, care))
                        used.add((value | bit, care))
        primes |= current - used
        current = merged
    return sorted(primes)


def _covers(implicant: tuple[int, int], minterm: int) -> bool:
    value, care = implicant
    return (minterm & care) == value


def _minimal_cover(primes: list[tuple[int, int]], minterms: list[int]) -> list[tuple[int, int]]:
    """Exact minimum cover (branch and bound) of the minterms by prime implicants."""
    cover_sets = [frozenset(m for m in minterms if _covers(p, m)) for p in primes]
    universe = frozenset(minterms)

    def cost(chosen: Sequence[int]) -> tuple[int, int]:
        return (len(chosen), sum(bin(primes[i][1]).count("1") for i in chosen))

    if len(primes) > _EXACT_COVER_LIMIT:
        return [primes[i] for i in _greedy_cover(cover_sets, universe)]
    best: list[int] = _greedy_cover(cover_sets, universe)
    best_cost = cost(best)

    def search(uncovered: frozenset[int], chosen: list[int]) -> None:
        nonlocal best, best_cost
        if not uncovered:
            if cost(chosen) < best_cost:
                best, best_cost = list(chosen), cost(chosen)
            return
        if len(chosen) + 1 > best_cost[0]:
            return
        pivot = min(uncovered)  # every cover must pick one prime covering this minterm
        for i, covered in enumerate(cover_sets):
            if pivot in covered:
                chosen.append(i)
                search(uncovered - covered, chosen)
                chosen.pop()

    search(universe, [])
    return [primes[i] for i in sorted(best)]


def _greedy_cover(cover_sets: list[frozenset[int]], universe: frozenset[int]) -> list[int]:
    uncovered = set(universe)
    chosen: list[int] = []
    while uncovered:
        i = max(range(len(cover_sets)), key=lambda j: len(cover_sets[j] & uncovered))
        chosen.append(i)
        uncovered -= cover_sets[i]
    return chosen


def format_literal(atom_text: str, positive: bool) -> str:
    """``psi_r`` / ``!psi_r``; inline comparisons are parenthesised so the text parses."""
    text = atom_text if atom_text.isidentifier() else f"({atom_text})"
    return text if positive else f"!{text}"


def format_dnf(clauses: DNFClauses, atom_texts: Sequence[str]) -> str:
    """Readable text of a DNF over the printed atoms (``true`` / ``false`` for constants)."""
    if not clauses:
        return "false"
    parts = []
    for clause in clauses:
        if not clause:
            return "true"
        lits = [format_literal(atom_texts[a], p) for a, p in clause]
        body = " & ".join(lits)
        parts.append(f"({body})" if len(clause) > 1 and len(clauses) > 1 else body)
    return " | ".join(parts)


@dataclass(frozen=True, slots=True)
class Guard:
    """An edge guard: exact truth table plus a minimal DNF of the same function."""

    table: int
    clauses: DNFClauses

    @staticmethod
    def from_table(table: int, n_atoms: int) -> Guard:
        """The guard with this truth table, its DNF minimised."""
        return Guard(table & full_table(n_atoms), minimal_dnf(table, n_atoms))

    def holds(self, valuation: int) -> bool:
        """The guard's exact value under a valuation."""
        return bool((self.table >> valuation) & 1)

    def text(self, atom_texts: Sequence[str]) -> str:
        """The guard's minimal DNF as readable text over the printed atoms."""
        return format_dnf(self.clauses, atom_texts)
