"""Residual languages: what remains to be satisfied from an automaton state, and the map from
one automaton's states to another's with the same residual.

The *residual* of state ``q`` of a complete DFA is the set of words accepted when reading
starts at ``q``, *together with* whether ``q`` itself accepts (the empty rest of a trajectory:
an episode can end there). Two states with equal residuals behave alike from then on and are
worth the same to an agent, so a critic of one serves the other (theory sec. 8).

* :func:`residual` is the language started at ``q``; :func:`residual_fingerprint` hashes it
  with ``q``'s acceptance (:func:`residual_hash`), so that an accepting and a non-accepting
  state that behave alike afterwards get different fingerprints.
* :func:`product_language` reads a :class:`~skillbank.automata.product.ProductFSPA` as a
  complete DFA *in the product's own state numbering* (terminal states absorbing).
* :func:`state_map` maps every reachable state of one language to the state of another with
  the same residual, by a breadth-first search over pairs of states from the two starts; it
  exists exactly when the two languages are equal (and is then unique up to equal residuals),
  and the search refuses languages that differ with a shortest distinguishing word.

Every search is bounded by the current work budget (:mod:`skillbank.budget`).
"""

from __future__ import annotations

import hashlib
import json
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank import budget
from skillbank.automata.language import Language, _projection, fingerprint
from skillbank.errors import AutomatonError

IntArray = NDArray[np.int64]

#: Version of the residual fingerprint; part of every such fingerprint.
RESIDUAL_VERSION = 1


def _reachable_from(nxt: IntArray, start: int) -> list[int]:
    seen = [start]
    index = {start: 0}
    i = 0
    while i < len(seen):
        for dst in np.unique(nxt[seen[i]]).tolist():
            if dst not in index:
                index[dst] = len(seen)
                seen.append(dst)
        i += 1
    return seen


def residual(lang: Language, q: int) -> Language:
    """The language read from state ``q`` of ``lang`` (``q`` renumbered 0, only the states
    reachable from it kept)."""
    if not 0 <= q < lang.n_states:
        raise AutomatonError(f"no state {q} (states are 0..{lang.n_states - 1})")
    order = _reachable_from(lang.next, q)
    renumber = np.full(lang.n_states, -1, dtype=np.int64)
    renumber[order] = np.arange(len(order))
    return Language(lang.atoms, renumber[lang.next[order]], lang.accepting[order].copy())


def residual_fingerprint(lang: Language, q: int) -> str:
    """sha256 of state ``q``'s residual language and whether ``q`` accepts: equal for two
    states (of any automata over the same predicates) iff they accept the same continuations
    and agree on the empty one."""
    return residual_hash(bool(lang.accepting[q]), fingerprint(residual(lang, q)))


def residual_hash(accepting: bool, language: str) -> str:
    """sha256 of a state's acceptance and the :func:`fingerprint` of its residual language:
    the residual fingerprint, however the residual language was obtained."""
    doc = {"v": RESIDUAL_VERSION, "accepting": bool(accepting), "language": language}
    text = json.dumps(doc, separators=(",", ":"), sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def residual_fingerprints(lang: Language) -> tuple[str, ...]:
    """:func:`residual_fingerprint` of every state."""
    out = []
    for q in range(lang.n_states):
        budget.check_time()
        out.append(residual_fingerprint(lang, q))
    return tuple(out)


def state_residuals(lang: Language) -> tuple[tuple[str, bool], ...]:
    """Every state's :func:`residual_fingerprint` and acceptance, in state order (what the
    registry stores per version)."""
    prints = residual_fingerprints(lang)
    return tuple((fp, bool(lang.accepting[q])) for q, fp in enumerate(prints))


def product_language(prod: Any) -> Language:
    """A :class:`~skillbank.automata.product.ProductFSPA` as a complete DFA over its atoms,
    states numbered as the product numbers them (every reachable state materialised);
    terminal states loop on every valuation."""
    prod.explore()
    n_atoms = len(prod.atoms)
    n = prod.n_states
    budget.check_size("product_states", n)
    nxt = np.zeros((n, 1 << n_atoms), dtype=np.int64)
    for q in range(n):
        budget.check_time()
        for dst, table in prod.successor_tables(q).items():
            bits = np.array([(table >> v) & 1 for v in range(1 << n_atoms)], dtype=bool)
            nxt[q, bits] = dst
    if prod.n_states != n:  # successor tables only reach explored states
        raise AutomatonError("the product grew while its successor tables were read")
    accepting = np.array([prod.is_accepting(q) for q in range(n)], dtype=bool)
    return Language(tuple(prod.atoms), nxt, accepting)


def state_map(source: Language, target: Language) -> IntArray:
    """For every state of ``source``, the state of ``target`` with the same residual
    language (``-1`` for a state not reachable from the start).

    Reads both automata on every valuation of the union of their atoms, from the pair of
    starts. Two states reached together after a non-empty word must agree on acceptance;
    if they do not, the languages differ and an :class:`AutomatonError` names a shortest
    word telling them apart. The starts' own acceptance is not compared (the empty word is
    never asked about), unless a non-empty word leads back to them.
    """
    union = tuple(sorted(set(source.atoms) | set(target.atoms)))
    if len(union) > 20:
        raise AutomatonError(f"{len(union)} atoms together: too many to read every valuation")
    src_cols = _projection(source.atoms, union)
    dst_cols = _projection(target.atoms, union)
    out = np.full(source.n_states, -1, dtype=np.int64)
    parent: dict[tuple[int, int], tuple[tuple[int, int], int] | None] = {(0, 0): None}
    queue: deque[tuple[int, int]] = deque([(0, 0)])
    checked: set[tuple[int, int]] = set()
    while queue:
        budget.check_time()
        pair = queue.popleft()
        p, t = pair
        if out[p] < 0:
            out[p] = t
        succ_p = source.next[p, src_cols]
        succ_t = target.next[t, dst_cols]
        pairs = np.unique(np.stack([succ_p, succ_t], axis=1), axis=0)
        for sp, st in pairs.tolist():
            key = (int(sp), int(st))
            if key not in checked:
                checked.add(key)
                if bool(source.accepting[sp]) != bool(target.accepting[st]):
                    v = int(np.flatnonzero((succ_p == sp) & (succ_t == st))[0])
                    word = [*_word(parent, pair), v]
                    raise AutomatonError(
                        "the languages differ: after the valuations "
                        f"{_describe(word, union)} one accepts and the other does not"
                    )
            if key not in parent:
                budget.check_size("product_states", len(parent) + 1)
                v = int(np.flatnonzero((succ_p == sp) & (succ_t == st))[0])
                parent[key] = (pair, v)
                queue.append(key)
    return out


def _word(
    parent: dict[tuple[int, int], tuple[tuple[int, int], int] | None], key: tuple[int, int]
) -> list[int]:
    word: list[int] = []
    step = parent[key]
    while step is not None:
        prev, v = step
        word.append(v)
        step = parent[prev]
    return word[::-1]


def _describe(word: list[int], atoms: tuple[str, ...]) -> str:
    def one(v: int) -> str:
        true = [a for i, a in enumerate(atoms) if (v >> i) & 1]
        return "{" + ", ".join(true) + "}"

    return " ".join(one(v) for v in word)
