"""What checking a bundle's automaton costs, by the number of predicates of its spec.

For ``F p1 & ... & F pn`` over ``n`` distinct predicates of the grid world (``2**n`` automaton
states, ``3**n`` edges), in one run:

* ``rebuild``: the FSPA built from the spec with no bound (``to_fspa``), what admission did
  for every bundle before comparing it with the bundle's own;
* ``wrong``: admission (``check_own_fspa`` within the default work budget) of a bundle whose
  FSPA is that of another spec: refused on its spec and atoms, untranslated;
* ``claiming``: the same for an FSPA document that claims the spec and its atoms but not its
  states: refused after the translation, before any guard is minimised (or refused by the
  automaton-state bound).

    python bench/admission_work.py            # n = 6 .. 10
    python bench/admission_work.py --max 12 --no-rebuild
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable
from typing import Any

from skillbank.automata import to_fspa
from skillbank.automata.serialize import atoms_json
from skillbank.budget import WorkLimits, within
from skillbank.errors import SkillbankError
from skillbank.registry.admission import check_own_fspa
from skillbank.sim import world_signature
from skillbank.spec import atoms, parse

WORLD = "skillbank/GridWorld-v0"


def conjunction(n: int) -> str:
    """``F (x < 1) & F (y < 1) & F (x < 2) & ...`` over ``n`` predicates."""
    return " & ".join(f"F ({'xy'[i % 2]} < {i // 2 + 1})" for i in range(n))


def _timed(run: Callable[[], object]) -> tuple[float, str]:
    start = time.perf_counter()
    try:
        run()
        outcome = "admitted"
    except SkillbankError as exc:
        why = exc.details.get("differs") or exc.details.get("resource")
        outcome = f"{type(exc).__name__}: {why}"
    return time.perf_counter() - start, outcome


def _admit(spec: str, formula: Any, signature: Any, fspa: dict[str, Any]) -> None:
    limits = WorkLimits()
    with within(limits, limits.admission_seconds, "checking the bundle", "-"):
        check_own_fspa(spec, fspa, formula, signature)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--min", type=int, default=6)
    parser.add_argument("--max", type=int, default=10)
    parser.add_argument("--no-rebuild", action="store_true", help="skip the unbounded build")
    args = parser.parse_args()
    signature = world_signature(WORLD)
    other = to_fspa(parse("F b", signature), signature).to_json()
    for n in range(args.min, args.max + 1):
        spec = conjunction(n)
        formula = parse(spec, signature)
        claimed = {**other, "spec": str(formula), "atoms": atoms_json(signature, atoms(formula))}
        row = f"n={n:2d} ({1 << n:5d} states, {len(spec):3d} chars):"
        if not args.no_rebuild:
            seconds, _ = _timed(functools.partial(to_fspa, formula, signature))
            row += f"  rebuild {seconds:6.2f} s"
        for label, fspa in (("wrong", other), ("claiming", claimed)):
            seconds, outcome = _timed(functools.partial(_admit, spec, formula, signature, fspa))
            row += f"  {label} {seconds:5.2f} s ({outcome})"
        print(row, flush=True)


if __name__ == "__main__":
    main()
