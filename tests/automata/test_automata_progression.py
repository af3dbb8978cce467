"""The symbolic progression (decision diagrams) against explicit per-valuation progression."""

from __future__ import annotations

import random

from automata_reference import ATOMS, random_formula

from skillbank.automata._dd import ProgressionDD
from skillbank.automata._formula import FormulaTable


def test_diagram_successors_equal_explicit_progression() -> None:
    rng = random.Random(11)
    index = {name: i for i, name in enumerate(ATOMS)}
    checked = 0
    for _ in range(150):
        table = FormulaTable(len(ATOMS))
        root = table.from_ast(random_formula(rng, 4), index)
        dd = ProgressionDD(table)
        frontier = [table.initial_state(root)]
        seen = set(frontier)
        while frontier and len(seen) < 40:
            state = frontier.pop()
            paths = dd.paths(dd.successors(state))
            for v in range(1 << len(ATOMS)):
                matching = [
                    dnf for dnf, lits in paths if all(bool((v >> a) & 1) == p for a, p in lits)
                ]
                assert len(matching) == 1, "paths must partition the valuations"
                expected = table.step_state(state, v)
                assert matching[0] == expected
                checked += 1
                if expected not in seen:
                    seen.add(expected)
                    frontier.append(expected)
    assert checked > 1000
