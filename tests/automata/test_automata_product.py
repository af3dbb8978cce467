"""Product FSPAs: acceptance, traps, relevance, the structural D, lazy and eager modes."""

from __future__ import annotations

import random

import numpy as np
import pytest
from automata_reference import abcd_signature, random_formula
from hypothesis import given, settings
from hypothesis import strategies as st

from skillbank.acceptance import Acceptance
from skillbank.automata import FSPA, to_fspa
from skillbank.automata.product import ProductFSPA, product
from skillbank.automata.protocol import Automaton
from skillbank.errors import AutomatonError
from skillbank.spec import StateSignature, parse

SIG = abcd_signature()
GRID = StateSignature.build(2, {"x": 0, "y": 1}, {"r": "x > 5", "g": "y > 5", "b": "x < 1"})


def fspa(text: str, sig: StateSignature = GRID) -> FSPA:
    return to_fspa(parse(text, sig), sig)


def test_and_product_is_final_only_where_both_components_are() -> None:
    a, b = fspa("F r & F g"), fspa("F b")
    p = product([a, b], Acceptance.all(2))
    assert p.n_states == 8  # 4 x 2, all reachable
    finals = [q for q in range(p.n_states) if p.is_final(q)]
    assert [p.component_states(q) for q in finals] == [(next(iter(a.final)), 1)]
    for q in range(p.n_states):
        qa, qb = p.component_states(q)
        assert p.is_final(q) == (qa in a.final and qb in b.final)
        # Under AND a final component is irrelevant; the others stay relevant.
        expected = tuple(i for i, qi in enumerate((qa, qb)) if qi not in (a, b)[i].final)
        assert p.relevant(q) == ((), expected)[not p.is_final(q)]
    assert isinstance(p, Automaton)
    assert p.encoding_dim == 6


def test_or_product_ends_when_either_component_is_final() -> None:
    a, b = fspa("F r & F g"), fspa("F b")
    p = product([a, b], "0 | 1")
    for q in range(p.n_states):
        qa, qb = p.component_states(q)
        assert p.is_final(q) == (qa in a.final or qb in b.final)
        if p.is_final(q):
            assert p.relevant(q) == ()
            assert p.D(q) == ()


def test_product_traps_are_merged_and_absorbing() -> None:
    a, b = fspa("G !r & F g"), fspa("G !b & F g")
    p = product([a, b], Acceptance.all(2))
    traps = [q for q in range(p.n_states) if p.is_trap(q)]
    assert len(traps) == 1 and p.trap == traps[0]
    (trap,) = traps
    assert p.step(trap, np.array([0.0, 9.0])) == trap
    # Under OR one trapped component is not enough to trap the product.
    o = product([a, b], Acceptance.any(2))
    q = o.step(0, np.array([9.0, 0.0]))  # r seen: component 0 trapped, component 1 alive
    assert not o.is_trap(q)
    assert o.relevant(q) == (1,)
    assert o.step(q, np.array([0.0, 0.0])) == o.trap  # b seen: both trapped


def test_nested_acceptance_relevance() -> None:
    comps = [fspa("F r"), fspa("F g"), fspa("F b")]
    p = product(comps, Acceptance.parse("0 & (1 | 2)"))
    q = p.step(0, np.array([3.0, 9.0]))  # g: component 1 final
    assert p.component_states(q)[1] in comps[1].final
    assert p.relevant(q) == (0,)  # component 2 can no longer change the outcome
    assert not p.is_final(q)


def _products() -> st.SearchStrategy[ProductFSPA]:
    def build(seed: int, n: int, nested: bool) -> ProductFSPA:
        rng = random.Random(seed)
        comps = [to_fspa(random_formula(rng, 3), SIG) for _ in range(n)]
        if nested and n == 3:
            return product(comps, "0 & (1 | 2)", lazy=bool(seed % 2))
        acc = Acceptance.all(n) if rng.random() < 0.5 else Acceptance.any(n)
        return product(comps, acc, lazy=bool(seed % 2))

    return st.builds(build, st.integers(0, 10**9), st.integers(1, 3), st.booleans())


@settings(max_examples=120, deadline=None)
@given(_products(), st.integers(0, 2**32 - 1))
def test_product_reward_is_the_max_of_the_relevant_component_rewards(
    p: ProductFSPA, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    q = 0
    for _ in range(6):  # walk a little so that product states of every kind come up
        q = p.step(q, rng.normal(size=4))
    p.explore(max_states=200)
    qs = rng.integers(0, p.n_states, size=40)
    states = rng.normal(size=(40, 4))
    for actionable_only in (True, False):
        got = p.d_robustness(qs, states, actionable_only)
        expected = np.full(40, -np.inf)
        for k, qq in enumerate(qs.tolist()):
            comp = p.component_states(qq)
            for i in p.relevant(qq):
                rho = p.components[i].d_robustness([comp[i]], states[k : k + 1], actionable_only)
                expected[k] = max(expected[k], rho[0])
        np.testing.assert_array_equal(got, expected)
    penalty = 0.25
    indicator = p.reward(qs, states, "indicator", penalty)
    dense = p.reward(qs, states, "dense", penalty)
    for k, qq in enumerate(qs.tolist()):
        comp = p.component_states(qq)
        rel = p.relevant(qq)
        ind = [
            p.components[i].reward([comp[i]], states[k : k + 1], "indicator", penalty)[0]
            for i in rel
        ]
        assert indicator[k] == (max(ind) if ind else -penalty)
        # Dense rewards are 0 where a component has no clause in force at s (none, or all
        # gated off by non-actionable literals); the max identity holds where each has one.
        active = [
            np.isfinite(p.components[i].d_robustness([comp[i]], states[k : k + 1])[0]) for i in rel
        ]
        if rel and all(active):
            den = [
                p.components[i].reward([comp[i]], states[k : k + 1], "dense", penalty)[0]
                for i in rel
            ]
            assert dense[k] == max(den)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**9))
def test_lazy_and_eager_products_agree(seed: int) -> None:
    rng = random.Random(seed)
    comps = [to_fspa(random_formula(rng, 3), SIG) for _ in range(2)]
    eager = product(comps, "0 & 1")
    lazy = product(comps, "0 & 1", lazy=True)
    nrng = np.random.default_rng(seed)
    qe = ql = 0
    for _ in range(12):
        s = nrng.choice([-1.0, 1.0], size=4)
        qe, ql = eager.step(qe, s), lazy.step(ql, s)
        assert eager.component_states(qe) == lazy.component_states(ql) or (
            eager.is_trap(qe) and lazy.is_trap(ql)
        )
        assert eager.is_final(qe) == lazy.is_final(ql)
        assert eager.is_accepting(qe) == lazy.is_accepting(ql)
    assert lazy.n_states <= eager.n_states
    batch = nrng.choice([-1.0, 1.0], size=(30, 4))
    qs = nrng.integers(0, eager.n_states, size=30)
    assert eager.step_batch(qs, batch).tolist() == [
        eager.step(int(q), s) for q, s in zip(qs, batch, strict=True)
    ]


def test_lazy_conjunction_of_eight_never_enumerates_the_product() -> None:
    n = 8
    fields = {f"x{i}": i for i in range(2 * n)}
    preds = {f"a{i}": f"x{2 * i} > 0.5" for i in range(n)}
    preds |= {f"b{i}": f"x{2 * i + 1} > 0.5" for i in range(n)}
    sig = StateSignature.build(2 * n, fields, preds)
    comps = [fspa(f"F(a{i} & F b{i})", sig) for i in range(n)]
    p = product(comps, Acceptance.all(n), lazy=True)
    assert p.n_states == 1
    rng = np.random.default_rng(0)
    qs = np.zeros(64, dtype=np.int64)
    for _ in range(20):
        qs = p.step_batch(qs, (rng.random((64, 2 * n)) < 0.05).astype(float))
    assert 1 < p.n_states < 3**n
    enc = p.encode(qs)
    assert enc.shape == (64, 3 * n) and np.all(enc.sum(axis=1) == n)


def test_bad_products_are_refused_clearly() -> None:
    a = fspa("F r")
    other = to_fspa(parse("F a", SIG), SIG)
    with pytest.raises(AutomatonError, match="different state signature"):
        product([a, other], Acceptance.all(2))
    with pytest.raises(AutomatonError, match=r"names component\(s\) \[2\]"):
        product([a, a], "0 & 2")
    with pytest.raises(AutomatonError, match="at least one"):
        product([], Acceptance.all(1))
    with pytest.raises(AutomatonError, match="column 5"):
        Acceptance.parse("0 & )")
    with pytest.raises(AutomatonError, match="operator"):
        Acceptance.tree(("xor", 0, 1))
    p = product([a, a], "0 & 1")
    with pytest.raises(AutomatonError, match="not a product state"):
        p.state_id((5, 5))
    with pytest.raises(AutomatonError, match="no product state"):
        p.is_final(99)


def test_product_edges_and_dot() -> None:
    a, b = fspa("F r & F g"), fspa("F b")
    p = product([a, b], Acceptance.all(2))
    full = (1 << (1 << len(p.atoms))) - 1
    for q in range(p.n_states):
        tables = p.successor_tables(q)
        covered = 0
        for table in tables.values():
            assert covered & table == 0
            covered |= table
        assert covered == full
    dot = p.to_dot()
    assert dot.startswith("digraph ProductFSPA {")
    assert "0 & 1" in dot
    assert dot.count("doublecircle") == 1
