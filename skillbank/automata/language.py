"""Languages of FSPAs and products: canonical forms, fingerprints, equivalence and inclusion.

A skill's *language* is the set of non-empty trajectories its FSPA accepts, seen through the
valuations of its predicates (a trajectory is a word of valuations; theory sec. 2). Two specs
over the same world mean the same task iff their languages are equal, whatever their text.

* :class:`Language` is a complete DFA over named atoms (sorted printed texts), read from an
  :class:`~skillbank.automata.fspa.FSPA`, its JSON document, or the product of FSPAs under an
  :class:`~skillbank.acceptance.Acceptance` (the Boolean combination of their
  languages; terminal product states being absorbing does not change it, because a final
  component stays accepting and a trapped one rejecting).
* :func:`canonical` re-minimises a language over the atoms that matter (an atom matters iff
  some state's successor changes when only that atom flips), lets the start's acceptance be
  whichever gives fewer states (the empty word is never asked about) and renumbers the states
  breadth first, successors in order of valuation. The result depends on the language alone,
  so its :func:`fingerprint` (sha256 of the canonical form) is equal for equal languages and
  different otherwise (up to a sha256 collision).
* :func:`compare` decides ``L(A) = L(B)``, ``L(A) <= L(B)`` exactly by a breadth-first search
  over pairs of states on the union of the atoms, and returns a shortest counterexample.

Every search is bounded by the current work budget (:mod:`skillbank.budget`): pairs and
product states count as ``product_states``, and every loop checks the deadline.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from skillbank import budget
from skillbank.acceptance import Acceptance
from skillbank.automata.fspa import FSPA, table_bits
from skillbank.automata.translate import MAX_ATOMS
from skillbank.errors import AutomatonError

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Version of the canonical form; part of every fingerprint.
FINGERPRINT_VERSION = 1


@dataclass(frozen=True, eq=False)
class Language:
    """A complete DFA over valuations of ``atoms`` (bit ``i`` of a valuation: ``atoms[i]``).

    ``next[q, v]`` is the successor of ``q`` under valuation ``v``; state 0 is initial; a
    non-empty word is accepted iff it ends in a state with ``accepting[q]``.
    """

    atoms: tuple[str, ...]
    next: IntArray
    accepting: BoolArray

    @property
    def n_states(self) -> int:
        """Number of states of the complete DFA."""
        return int(self.next.shape[0])

    def accepts(self, word: Sequence[int]) -> bool:
        """Whether the non-empty word of valuations is in the language."""
        if not word:
            raise AutomatonError("the empty word is never asked about")
        q = 0
        for v in word:
            q = int(self.next[q, v])
        return bool(self.accepting[q])


def language_of(fspa: FSPA) -> Language:
    """The language of an FSPA."""
    acc = np.zeros(fspa.n_states, dtype=bool)
    acc[sorted(fspa.accepting)] = True
    return Language(fspa.atoms, np.array(fspa.next_table, dtype=np.int64), acc)


def language_of_document(doc: Mapping[str, Any]) -> Language:
    """The language of a stored FSPA document (``FSPA.to_json()``), read from its atoms,
    states and edge tables alone (no guard is minimised)."""
    try:
        atoms = tuple(str(a["text"]) for a in doc["atoms"])
        n_states = int(doc["n_states"])
        n = len(atoms)
        if n > MAX_ATOMS or n_states < 1:
            raise AutomatonError(f"an FSPA document with {n} atoms and {n_states} states")
        budget.check_size("automaton_states", n_states)
        nxt = np.full((n_states, 1 << n), -1, dtype=np.int64)
        for edge in doc["edges"]:
            nxt[int(edge["src"]), table_bits(int(edge["table"], 16), n)] = int(edge["dst"])
        acc = np.zeros(n_states, dtype=bool)
        for state in doc["states"]:
            acc[int(state["id"])] = state["accepting"] is True
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise AutomatonError(f"invalid FSPA document: {type(exc).__name__}: {exc}") from None
    if (nxt < 0).any():
        raise AutomatonError("invalid FSPA document: a state lacks an edge for some valuation")
    return Language(atoms, nxt, acc)


def _projection(sub: Sequence[str], union: Sequence[str]) -> IntArray:
    """For every valuation ``u`` over ``union``, the valuation over ``sub`` it restricts to."""
    position = {t: i for i, t in enumerate(union)}
    u = np.arange(1 << len(union), dtype=np.int64)
    v = np.zeros_like(u)
    for k, atom in enumerate(sub):
        v |= ((u >> position[atom]) & 1) << k
    return v


def language_of_product(fspas: Sequence[FSPA], acceptance: Acceptance | str) -> Language:
    """The language of the product of ``fspas`` under ``acceptance``: a word is accepted iff
    the acceptance formula holds with component ``i`` true iff FSPA ``i`` accepts the word.

    Explores the reachable tuples of component states breadth first over the union of the
    components' atoms (at most ``MAX_ATOMS``).
    """
    acc = Acceptance.parse(acceptance) if isinstance(acceptance, str) else acceptance
    acc.check(len(fspas))
    if not fspas:
        raise AutomatonError("a product needs at least one component automaton")
    union = tuple(sorted({a for f in fspas for a in f.atoms}))
    if len(union) > MAX_ATOMS:
        raise AutomatonError(f"the product has {len(union)} atoms; at most {MAX_ATOMS}")
    tables = [f.next_table[:, _projection(f.atoms, union)] for f in fspas]
    comp_acc = [np.isin(np.arange(f.n_states), sorted(f.accepting)) for f in fspas]
    sizes = [f.n_states for f in fspas]
    strides = np.cumprod([1, *sizes[:-1]]).astype(np.int64)
    start = (0,) * len(fspas)
    ids: dict[tuple[int, ...], int] = {start: 0}
    order = [start]
    rows: list[IntArray] = []
    i = 0
    while i < len(order):
        budget.check_time()
        state = order[i]
        i += 1
        keys = np.zeros(tables[0].shape[1], dtype=np.int64)
        for table, q, stride in zip(tables, state, strides.tolist(), strict=True):
            keys += table[q] * stride
        uniq, inverse = np.unique(keys, return_inverse=True)
        dst = np.empty(uniq.shape[0], dtype=np.int64)
        for j, key in enumerate(uniq.tolist()):
            tup = tuple((key // int(s)) % n for s, n in zip(strides, sizes, strict=True))
            found = ids.get(tup)
            if found is None:
                found = ids[tup] = len(order)
                order.append(tup)
                budget.check_size("product_states", len(order))
            dst[j] = found
        rows.append(dst[inverse.reshape(-1)])
    accepting = np.array(
        [acc.evaluate([bool(comp_acc[k][q]) for k, q in enumerate(t)]) for t in order],
        dtype=bool,
    )
    return Language(union, np.stack(rows), accepting)


# -- canonical form and fingerprint -----------------------------------------------------------


def _minimise(nxt: IntArray, accepting: BoolArray, start: int) -> tuple[IntArray, BoolArray]:
    """Moore refinement of the part reachable from ``start``, then breadth-first numbering
    from ``start`` with successors in order of valuation."""
    reach = _reachable(nxt, start)
    sub_index = -np.ones(nxt.shape[0], dtype=np.int64)
    sub_index[reach] = np.arange(reach.shape[0])
    sub = sub_index[nxt[reach]]
    cls = accepting[reach].astype(np.int64)
    n_classes = len(np.unique(cls))
    while True:
        budget.check_time()
        signature = np.concatenate([cls[:, None], cls[sub]], axis=1)
        _, new = np.unique(signature, axis=0, return_inverse=True)
        new = new.reshape(-1).astype(np.int64)
        count = int(new.max()) + 1
        cls = new
        if count == n_classes:
            break
        n_classes = count
    quotient = np.zeros((n_classes, nxt.shape[1]), dtype=np.int64)
    quotient[cls] = cls[sub]
    q_acc = np.zeros(n_classes, dtype=bool)
    q_acc[cls] = accepting[reach]
    first = int(cls[sub_index[start]])
    number = {first: 0}
    order = [first]
    i = 0
    while i < len(order):
        for dst in quotient[order[i]].tolist():
            if dst not in number:
                number[dst] = len(order)
                order.append(dst)
        i += 1
    renumber = np.array([number[c] for c in range(n_classes)], dtype=np.int64)
    out = np.empty_like(quotient)
    out[renumber] = renumber[quotient]
    out_acc = np.empty_like(q_acc)
    out_acc[renumber] = q_acc
    return out, out_acc


def _reachable(nxt: IntArray, start: int) -> IntArray:
    seen = np.zeros(nxt.shape[0], dtype=bool)
    seen[start] = True
    frontier = np.array([start], dtype=np.int64)
    while frontier.size:
        budget.check_time()
        succ = np.unique(nxt[frontier])
        frontier = succ[~seen[succ]]
        seen[frontier] = True
    return np.flatnonzero(seen).astype(np.int64)


def _minimise_free_start(nxt: IntArray, accepting: BoolArray) -> tuple[IntArray, BoolArray]:
    """Minimal DFA of the non-empty-word language: the start's flag is free, so a re-entered
    start is split off as a copy, and whichever flag gives fewer states wins (ties: False)."""
    start = 0
    if (nxt == 0).any():
        nxt = np.concatenate([nxt, nxt[:1]], axis=0)
        accepting = np.concatenate([accepting, [False]])
        start = nxt.shape[0] - 1
    best: tuple[IntArray, BoolArray] | None = None
    for flag in (False, True):
        flags = accepting.copy()
        flags[start] = flag
        candidate = _minimise(nxt, flags, start)
        if best is None or candidate[0].shape[0] < best[0].shape[0]:
            best = candidate
    if best is None:  # pragma: no cover - the loop runs twice
        raise AutomatonError("minimisation produced no automaton")
    return best


def relevant_atoms(lang: Language) -> tuple[str, ...]:
    """The atoms the language depends on (in a minimal DFA: those whose flip changes some
    successor)."""
    nxt, _ = _minimise_free_start(lang.next, lang.accepting)
    return _flipping_atoms(lang.atoms, nxt)


def _flipping_atoms(atoms: tuple[str, ...], nxt: IntArray) -> tuple[str, ...]:
    """The atoms of a minimal DFA's table whose flip changes some successor."""
    v = np.arange(nxt.shape[1], dtype=np.int64)
    return tuple(atom for i, atom in enumerate(atoms) if (nxt[:, v] != nxt[:, v ^ (1 << i)]).any())


def canonical(lang: Language) -> Language:
    """The canonical minimal DFA of the language over the atoms it depends on."""
    nxt, acc = _minimise_free_start(lang.next, lang.accepting)
    keep = _flipping_atoms(lang.atoms, nxt)  # minimal already: no second minimisation
    if keep != lang.atoms:
        # valuations over the kept atoms, the dropped ones false: columns with those bits clear
        position = {t: i for i, t in enumerate(lang.atoms)}
        u = np.arange(1 << len(keep), dtype=np.int64)
        cols = np.zeros_like(u)
        for k, atom in enumerate(keep):
            cols |= ((u >> k) & 1) << position[atom]
        nxt, acc = _minimise_free_start(nxt[:, cols], acc)
    return Language(keep, nxt, acc)


def canonical_document(lang: Language) -> dict[str, Any]:
    """The canonical form as a JSON-safe document (what the fingerprint hashes)."""
    c = canonical(lang)
    return {
        "v": FINGERPRINT_VERSION,
        "atoms": list(c.atoms),
        "accepting": [bool(a) for a in c.accepting.tolist()],
        "next": c.next.tolist(),
    }


def fingerprint(lang: Language) -> str:
    """sha256 (hex) of the canonical form: equal iff the languages are equal."""
    text = json.dumps(canonical_document(lang), separators=(",", ":"), sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def fingerprint_of(fspa: FSPA) -> str:
    """The language fingerprint of an FSPA."""
    return fingerprint(language_of(fspa))


def fingerprint_of_document(doc: Mapping[str, Any]) -> str:
    """The language fingerprint of a stored FSPA document."""
    return fingerprint(language_of_document(doc))


# -- equivalence and inclusion -----------------------------------------------------------------

Relation = Literal["equal", "subset"]


@dataclass(frozen=True)
class Comparison:
    """The answer of :func:`compare`.

    :param holds: whether the relation holds.
    :param states_searched: pairs of states the search visited (the size of the proof).
    :param atoms: the union of the two languages' atoms, that counterexample valuations use.
    :param counterexample: a shortest word (valuations over ``atoms``) in ``L(A)`` and not in
        ``L(B)`` or, for ``equal``, in exactly one of them; None when the relation holds.
    """

    holds: bool
    states_searched: int
    atoms: tuple[str, ...]
    counterexample: tuple[int, ...] | None = None

    def describe_counterexample(self) -> str:
        """The counterexample as readable valuations, e.g. ``[{r}, {g, r}]``."""
        if self.counterexample is None:
            return ""
        steps = []
        for v in self.counterexample:
            true = [a for i, a in enumerate(self.atoms) if (v >> i) & 1]
            steps.append("{" + ", ".join(true) + "}")
        return "[" + ", ".join(steps) + "]"


def compare(a: Language, b: Language, relation: Relation = "equal") -> Comparison:
    """Decide ``L(a) = L(b)`` or ``L(a) <= L(b)`` (non-empty words) by breadth-first search
    over the reachable pairs of states, on valuations of the union of their atoms.

    The relation fails iff some pair reached by a non-empty word has ``a`` accepting and ``b``
    not (or, for ``equal``, the two flags differ); the first such pair found gives a shortest
    counterexample.
    """
    if relation not in ("equal", "subset"):
        raise AutomatonError(f"unknown relation {relation!r}; expected 'equal' or 'subset'")
    union = tuple(sorted(set(a.atoms) | set(b.atoms)))
    if len(union) > MAX_ATOMS:
        raise AutomatonError(f"the two languages have {len(union)} atoms; at most {MAX_ATOMS}")
    ta = a.next[:, _projection(a.atoms, union)]
    tb = b.next[:, _projection(b.atoms, union)]
    nb = b.n_states
    parent: dict[int, tuple[int, int]] = {}
    order: list[int] = []
    queue = [0]  # the start pair (0, 0); its own flags are never asked about
    i = 0
    while i < len(queue):
        budget.check_time()
        key = queue[i]
        i += 1
        keys = ta[key // nb] * nb + tb[key % nb]
        uniq, first = np.unique(keys, return_index=True)
        for k, letter in zip(uniq.tolist(), first.tolist(), strict=True):
            if k in parent:
                continue
            parent[k] = (key, int(letter))
            order.append(k)
            budget.check_size("product_states", len(order))
            in_a, in_b = bool(a.accepting[k // nb]), bool(b.accepting[k % nb])
            bad = in_a != in_b if relation == "equal" else in_a and not in_b
            if bad:
                return Comparison(False, len(order), union, _word(parent, k))
            queue.append(k)
    return Comparison(True, len(order), union)


def _word(parent: Mapping[int, tuple[int, int]], key: int) -> tuple[int, ...]:
    word = []
    node = key
    while True:
        prev, letter = parent[node]
        word.append(letter)
        if prev == 0:
            break
        node = prev
    return tuple(reversed(word))


def equivalent(a: Language, b: Language) -> Comparison:
    """``L(a) = L(b)``."""
    return compare(a, b, "equal")


def includes(a: Language, b: Language) -> Comparison:
    """``L(a) <= L(b)``: every word ``a`` accepts, ``b`` accepts (``a`` implies ``b``)."""
    return compare(a, b, "subset")


__all__ = [
    "FINGERPRINT_VERSION",
    "Comparison",
    "Language",
    "canonical",
    "canonical_document",
    "compare",
    "equivalent",
    "fingerprint",
    "fingerprint_of",
    "fingerprint_of_document",
    "includes",
    "language_of",
    "language_of_document",
    "language_of_product",
    "relevant_atoms",
]
