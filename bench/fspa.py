"""Benchmark: TLTL -> FSPA translation against Spot, and product construction/stepping.

Run: ``.venv/bin/python bench/fspa.py``. Prints, per formula of a fixed suite, skillbank's and
Spot's translation times (same run, best of several repetitions), their ratio and the state
counts side by side (Spot's automaton completed with a sink, as skillbank's are complete); then
the time to build the reachable product of 2, 4 and 8 skills ``F(a_i & F b_i)``, eager and lazy,
and the time of the 8-skill lazy product's first 10,000 ``step`` calls.
"""

from __future__ import annotations

import functools
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
import spot

from skillbank.acceptance import Acceptance
from skillbank.automata import to_fspa
from skillbank.automata.product import product
from skillbank.spec import StateSignature, ast, parse

REPEATS = 5


def _chain(op: str, names: list[str]) -> str:
    """``F(a & F(b & F c))`` for op F, ``a U (b U c)`` for op U, ``a T (b T c)`` for op T."""
    text = f"F {names[-1]}" if op == "F" else names[-1]
    for name in reversed(names[:-1]):
        text = f"F({name} & {text})" if op == "F" else f"{name} {op} ({text})"
    return text


def suite() -> list[str]:
    """The fixed suite: the thesis' specs and common robot-task patterns (>= 50 formulas)."""
    p = [f"p{i}" for i in range(1, 9)]
    out = [
        "F r & F g",
        "F b",
        "F(r & F(g & F b))",
        "(hand -> F h) U b",
        "(F(r & F(g & F b))) & ((hand -> F h) U b)",
    ]
    out += [_chain("F", p[:k]) for k in range(2, 9)]
    out += [_chain("U", p[:k]) for k in range(2, 7)]
    out += [_chain("T", p[:k]) for k in range(2, 6)]
    out += [" & ".join(f"F {x}" for x in p[:k]) for k in range(2, 6)]
    out += [
        "G !obstacle & F goal",
        "G !obstacle & F(p1 & F goal)",
        "G !obstacle & F p1 & F p2",
        "G(!obstacle) & (!goal U p1) & F goal",
        "G F p1",
        "F G p1",
        "G F p1 & G F p2",
        "F G p1 | G F p2",
        "G(p1 -> F p2)",
        "G(p1 -> X p2)",
        "G(p1 -> X F p2)",
        "G(p1 -> F(p2 & F p3))",
        "F(p1 & X X p2)",
        "X X p1",
        "X(p1 & X p2)",
        "!p2 U p1",
        "(!p2 U p1) & F p2",
        "F p1 & G(p1 -> X G !p2)",
        "G(p1 -> (p2 U p3))",
        "F(p1 & G p2)",
        "G(p1 | p2) & F p3",
        "(p1 U p2) & (p3 U p4)",
        "G(!p1 | X !p1)",
        "F p1 -> F p2",
        "G(F p1 -> F p2)",
        "p1 U (p2 & G p3)",
        "F(p1 & (p2 U p3))",
        "G(p1 -> F p2) & G(p3 -> F p4)",
        "F(p1 & F p2) & G !obstacle & F(p3 & F p4)",
        "(p1 T p2) & G !obstacle",
        "F(p1 & X(p2 U p3))",
        "G(p1 -> (p2 T p3))",
    ]
    return out


def spot_text(f: ast.Formula) -> str:
    """Spot's LTLf syntax: TLTL's strong ``X`` is Spot's ``X[!]``; ``T`` is F(a & X[!] F b)."""
    if isinstance(f, ast.TrueF | ast.FalseF):
        return "1" if isinstance(f, ast.TrueF) else "0"
    if isinstance(f, ast.Atom):
        return f.name
    if isinstance(f, ast.Not):
        return f"!({spot_text(f.operand)})"
    if isinstance(f, ast.Next | ast.Eventually | ast.Always):
        op = {ast.Next: "X[!]", ast.Eventually: "F", ast.Always: "G"}[type(f)]
        return f"{op}({spot_text(f.operand)})"
    if isinstance(f, ast.Then):
        return f"F(({spot_text(f.left)}) & X[!] F({spot_text(f.right)}))"
    if isinstance(f, ast.And | ast.Or | ast.Implies | ast.Until):
        op = {ast.And: "&", ast.Or: "|", ast.Implies: "->", ast.Until: "U"}[type(f)]
        return f"(({spot_text(f.left)}) {op} ({spot_text(f.right)}))"
    raise TypeError(f)


def spot_dfa(text: str) -> int:
    """Spot's LTLf -> complete DFA; returns its state count."""
    aut = spot.translate(spot.from_ltlf(text), "Buchi", "deterministic", "state-based")
    return int(spot.complete(spot.to_finite(aut)).num_states())


def best_time(fn: Callable[[], object]) -> float:
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def signature_for(texts: list[str]) -> StateSignature:
    names: set[str] = set()
    for text in texts:
        f = parse(text)
        names |= {a.name for a in ast.atoms(f) if isinstance(a, ast.Atom)}
    ordered = sorted(names)
    fields = {f"x_{n}": i for i, n in enumerate(ordered)}
    return StateSignature.build(len(ordered), fields, {n: f"x_{n} > 0" for n in ordered})


def translation_table() -> tuple[list[float], list[tuple[int, int]]]:
    texts = suite()
    sig = signature_for(texts)
    ratios, counts = [], []
    print(f"{'formula':<58} {'ours ms':>8} {'spot ms':>8} {'ratio':>6} {'ours':>5} {'spot':>5}")
    for text in texts:
        formula = parse(text, sig)
        stext = spot_text(formula)
        ours = best_time(functools.partial(to_fspa, formula, sig))
        theirs = best_time(functools.partial(spot_dfa, stext))
        n_ours, n_spot = to_fspa(formula, sig).n_states, spot_dfa(stext)
        ratios.append(ours / theirs)
        counts.append((n_ours, n_spot))
        flag = "" if n_ours <= n_spot else "  <-- larger than Spot"
        print(
            f"{text[:58]:<58} {ours * 1e3:8.3f} {theirs * 1e3:8.3f} {ours / theirs:6.2f} "
            f"{n_ours:5d} {n_spot:5d}{flag}"
        )
    return ratios, counts


def product_table() -> float:
    print(f"\n{'product of F(a_i & F b_i)':<28} {'eager s':>9} {'states':>7} {'lazy s':>9}")
    lazy_steps = 0.0
    for n in (2, 4, 8):
        fields = {f"x{i}": i for i in range(2 * n)}
        preds = {f"a{i}": f"x{2 * i} > 0.5" for i in range(n)}
        preds |= {f"b{i}": f"x{2 * i + 1} > 0.5" for i in range(n)}
        sig = StateSignature.build(2 * n, fields, preds)
        comps = [to_fspa(parse(f"F(a{i} & F b{i})", sig), sig) for i in range(n)]
        start = time.perf_counter()
        eager = product(comps, Acceptance.all(n))
        t_eager = time.perf_counter() - start
        start = time.perf_counter()
        lazy = product(comps, Acceptance.all(n), lazy=True)
        t_lazy = time.perf_counter() - start
        print(f"{n:>2} skills{'':<20} {t_eager:9.4f} {eager.n_states:7d} {t_lazy:9.5f}")
        if n == 8:
            rng = np.random.default_rng(0)
            states = (rng.random((10_000, 2 * n)) < 0.1).astype(np.float64)
            q = lazy.initial
            start = time.perf_counter()
            for s in states:
                q = lazy.step(q, s)
                if lazy.is_terminal(q):
                    q = lazy.initial
            lazy_steps = time.perf_counter() - start
            print(
                f"8-skill lazy product, first 10,000 step calls: {lazy_steps:.3f} s "
                f"({lazy.n_states} states materialised of {eager.n_states})"
            )
    return lazy_steps


def main() -> int:
    ratios, counts = translation_table()
    median = statistics.median(ratios)
    larger = sum(ours > theirs for ours, theirs in counts)
    smaller = sum(ours < theirs for ours, theirs in counts)
    print(
        f"\n{len(counts)} formulas; median time ratio ours/Spot = {median:.2f} "
        f"(target <= 3); state counts: {smaller} smaller, "
        f"{len(counts) - smaller - larger} equal, {larger} larger than Spot's"
    )
    lazy_steps = product_table()
    ok = median <= 3.0 and larger == 0 and lazy_steps < 1.0
    print(f"\ntargets {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
