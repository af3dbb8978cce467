"""Composition by specification: which stored skills, composed how, have a spec's language.

:func:`plan_composition` splits the spec at its top-level Boolean structure (``&``, ``|`` and
their nesting) into temporal sub-formulas, and looks up, by language fingerprint, stored
skills for every sub-formula and for every group of operands of one junction (a stored
``F r & F g`` serves two conjuncts of ``F r & F g & F b``; the whole spec may be one skill).
Every candidate is confirmed equivalent to what it serves by a search over pairs of states.
A dynamic programme over the partitions of each junction's operands picks the combination
with the fewest distinct skills, then the latest versions (highest version ids), then the
shortest query text: the choice is deterministic.

The chosen query is then *checked*: the language of the product of the chosen skills' FSPAs
under the query's acceptance (the product :func:`skillbank.automata.product` builds) must
equal the spec's, by the same exact search; the plan records the states it searched. A
product whose language differs is never proposed.

When no combination exists, :class:`SpecNotCoveredError` names every sub-formula without a
skill, with the stored specs closest to it (those implying it and those it implies).

The registry supplies the stored skills through a :class:`Catalog`; everything here is the
automata and the search, with no database.
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from skillbank import budget
from skillbank.automata.fspa import FSPA, to_fspa
from skillbank.automata.language import (
    Language,
    equivalent,
    fingerprint,
    language_of,
    language_of_product,
)
from skillbank.automata.product import product
from skillbank.compose.query import Query, QueryAnd, QueryNode, QueryOr, SkillRef
from skillbank.errors import AutomatonError, SpecNotCoveredError
from skillbank.spec import ast
from skillbank.spec.signature import StateSignature

#: Junctions with at most this many operands have every group of operands looked up (2**n
#: groups); wider ones only their single operands and the whole junction.
MAX_GROUPED_OPERANDS = 8
#: Closest stored specs listed per uncovered sub-formula, per relation.
MAX_CLOSEST = 5


@dataclass(frozen=True)
class Candidate:
    """A live stored version, with its canonical language."""

    name: str
    version: int
    version_id: int
    spec: str
    fingerprint: str
    language: Language = field(repr=False)

    @property
    def label(self) -> str:
        """``name@version``."""
        return f"{self.name}@{self.version}"


class Catalog(Protocol):
    """The stored skills of one world, as composition by spec needs them."""

    def equivalent(self, fingerprints: Collection[str]) -> Mapping[str, Sequence[Candidate]]:
        """The live versions whose fingerprint is one of ``fingerprints``, by fingerprint."""
        ...

    def residuals(
        self, fingerprints: Collection[str]
    ) -> Mapping[str, Sequence[tuple[Candidate, int]]]:
        """The live versions having an automaton state whose residual fingerprint
        (:func:`skillbank.automata.residual.residual_fingerprint`) is one of
        ``fingerprints``, by fingerprint, each with that state, newest first: a stored
        critic read at that state serves a spec's state of the same residual."""
        ...

    def closest(
        self, language: Language, predicates: Sequence[str]
    ) -> Sequence[tuple[Candidate, Literal["implies", "implied_by"]]]:
        """Live versions using one of ``predicates`` whose language implies ``language`` or
        is implied by it."""
        ...

    def fspa(self, candidate: Candidate) -> FSPA:
        """The stored FSPA of a version."""
        ...


@dataclass(frozen=True)
class SpecNode:
    """A node of the spec's top-level Boolean structure: a junction or a temporal leaf."""

    kind: Literal["and", "or", "leaf"]
    formula: ast.Formula
    children: tuple[SpecNode, ...] = ()


def split_spec(formula: ast.Formula) -> SpecNode:
    """The top-level Boolean structure: nested ``&`` (and ``|``) flattened into one junction
    each, down to the first operator that is neither."""
    if isinstance(formula, ast.And | ast.Or):
        kind: Literal["and", "or"] = "and" if isinstance(formula, ast.And) else "or"
        operands: list[ast.Formula] = []
        stack: list[ast.Formula] = [formula]
        while stack:
            node = stack.pop()
            if type(node) is type(formula):
                stack.extend((node.right, node.left))
            else:
                operands.append(node)
        return SpecNode(kind, formula, tuple(split_spec(op) for op in operands))
    return SpecNode("leaf", formula)


def _junction(kind: str, formulas: Sequence[ast.Formula]) -> ast.Formula:
    out = formulas[0]
    for f in formulas[1:]:
        out = ast.And(out, f) if kind == "and" else ast.Or(out, f)
    return out


@dataclass(frozen=True)
class _Part:
    """A solution for a node or group: a query tree over candidates, and what it uses."""

    tree: QueryNode
    used: frozenset[int]
    served: tuple[tuple[str, Candidate], ...]  # (sub-formula text, candidate) per skill

    def key(self) -> tuple[int, tuple[int, ...], int]:
        ids = tuple(sorted(-i for i in self.used))
        return (len(self.used), ids, len(str(Query("", self.tree))))


def _ref(c: Candidate) -> SkillRef:
    return SkillRef(c.name, str(c.version))


@dataclass(frozen=True)
class Proof:
    """The check that the chosen query's product has exactly the spec's language."""

    equivalent: bool
    states_searched: int
    product_states: int
    spec_states: int

    def to_dict(self) -> dict[str, Any]:
        """The proof as JSON (what the composition records)."""
        return {
            "equivalent": self.equivalent,
            "states_searched": self.states_searched,
            "product_states": self.product_states,
            "spec_states": self.spec_states,
        }


@dataclass(frozen=True)
class SpecPlan:
    """Which stored skills, composed by which query, have the spec's language."""

    spec: str
    canonical_spec: str
    world_id: str
    query: Query
    served: tuple[tuple[str, Candidate], ...]
    proof: Proof

    def to_dict(self) -> dict[str, Any]:
        """What the composition records (``by_spec``)."""
        return {
            "spec": self.spec,
            "canonical_spec": self.canonical_spec,
            "world": self.world_id,
            "query": str(self.query),
            "skills": [
                {"formula": text, "skill": c.name, "version": c.version, "spec": c.spec}
                for text, c in self.served
            ],
            "proof": self.proof.to_dict(),
        }


class _Planner:
    def __init__(self, signature: StateSignature, catalog: Catalog) -> None:
        self.signature = signature
        self.catalog = catalog
        self.languages: dict[str, Language] = {}  # formula text -> language
        self.found: dict[str, Candidate] = {}  # formula text -> best equivalent candidate
        self.solved: dict[str, _Part | None] = {}

    def language(self, formula: ast.Formula) -> Language:
        text = str(formula)
        found = self.languages.get(text)
        if found is None:
            found = self.languages[text] = language_of(to_fspa(formula, self.signature))
        return found

    def groups(self, node: SpecNode) -> list[ast.Formula]:
        """Every formula to look up: the node, its operand groups, recursively."""
        out = [node.formula]
        n = len(node.children)
        if node.kind != "leaf" and n <= MAX_GROUPED_OPERANDS:
            for size in range(2, n):
                for combo in itertools.combinations(node.children, size):
                    out.append(_junction(node.kind, [c.formula for c in combo]))
        for child in node.children:
            out.extend(self.groups(child))
        return out

    def look_up(self, root: SpecNode) -> None:
        formulas = {str(f): f for f in self.groups(root)}
        prints: dict[str, list[str]] = {}
        for text, f in formulas.items():
            budget.check_time()
            prints.setdefault(fingerprint(self.language(f)), []).append(text)
        stored = self.catalog.equivalent(set(prints))
        for fp, texts in prints.items():
            for candidate in sorted(stored.get(fp, ()), key=lambda c: -c.version_id):
                if all(equivalent(candidate.language, self.languages[t]).holds for t in texts):
                    for t in texts:
                        self.found[t] = candidate
                    break

    def solve(self, node: SpecNode) -> _Part | None:
        text = str(node.formula)
        if text not in self.solved:
            self.solved[text] = self._solve(node)
        return self.solved[text]

    def _solve(self, node: SpecNode) -> _Part | None:
        text = str(node.formula)
        direct = self.found.get(text)
        if direct is not None:
            return _Part(_ref(direct), frozenset({direct.version_id}), ((text, direct),))
        if node.kind == "leaf":
            return None
        singles = [self.solve(child) for child in node.children]
        n = len(node.children)
        grouped = n <= MAX_GROUPED_OPERANDS
        best: dict[int, _Part | None] = {0: _Part(QueryAnd(()), frozenset(), ())}
        for mask in range(1, 1 << n):
            budget.check_time()
            low = (mask & -mask).bit_length() - 1
            rest = mask & ~(1 << low)
            options: list[_Part] = []
            subsets = _submasks(rest) if grouped else [0]
            for sub in subsets:
                group = sub | (1 << low)
                tail = best.get(mask & ~group)
                if tail is None:
                    continue
                part = self._group_part(node, group, singles)
                if part is not None:
                    options.append(self._join(node.kind, part, tail))
            best[mask] = min(options, key=_Part.key) if options else None
        return best[(1 << n) - 1]

    def _group_part(self, node: SpecNode, group: int, singles: list[_Part | None]) -> _Part | None:
        members = [i for i in range(len(node.children)) if (group >> i) & 1]
        if len(members) == 1:
            return singles[members[0]]
        if len(members) == len(node.children):
            return None  # the whole junction: looked up as the node itself
        formula = _junction(node.kind, [node.children[i].formula for i in members])
        c = self.found.get(str(formula))
        if c is None:
            return None
        return _Part(_ref(c), frozenset({c.version_id}), ((str(formula), c),))

    @staticmethod
    def _join(kind: str, part: _Part, tail: _Part) -> _Part:
        if not tail.used:
            return part
        cls = QueryAnd if kind == "and" else QueryOr
        operands: list[QueryNode] = [part.tree]
        operands.extend(tail.tree.operands if isinstance(tail.tree, cls) else (tail.tree,))
        return _Part(cls(tuple(operands)), part.used | tail.used, part.served + tail.served)

    def uncovered(self, node: SpecNode) -> list[SpecNode]:
        """The sub-formulas with no skill, below a node that has no solution."""
        if node.kind == "leaf":
            return [node]
        out: list[SpecNode] = []
        for child in node.children:
            if self.solve(child) is None:
                out.extend(self.uncovered(child))
        return out or [node]


def _submasks(mask: int) -> list[int]:
    out = []
    sub = mask
    while True:
        out.append(sub)
        if sub == 0:
            break
        sub = (sub - 1) & mask
    return out


def _predicates(formula: ast.Formula) -> list[str]:
    return sorted({a.name for a in ast.atoms(formula) if isinstance(a, ast.Atom)})


def plan_composition(
    formula: ast.Formula,
    signature: StateSignature,
    world_id: str,
    catalog: Catalog,
    text: str | None = None,
) -> SpecPlan:
    """The stored skills and query whose product has the language of ``formula`` (parsed
    against ``signature`` from ``text``); :class:`SpecNotCoveredError` when none exists.
    Bounded by the current work budget."""
    planner = _Planner(signature, catalog)
    root = split_spec(formula)
    spec_lang = planner.language(formula)
    planner.look_up(root)
    solution = planner.solve(root)
    if solution is None:
        raise _not_covered(planner, root)
    tree = solution.tree
    query = Query(text=str(Query("", tree)), tree=tree)
    by_ref = {_ref(c): c for _, c in solution.served}
    fspas = [catalog.fspa(by_ref[ref]) for ref in query.refs]
    acceptance = query.acceptance()
    product(fspas, acceptance, lazy=True)  # the product composition builds: its own checks
    prod_lang = language_of_product(fspas, acceptance)
    result = equivalent(prod_lang, spec_lang)
    if not result.holds:
        raise AutomatonError(
            f"the product of {query} does not have the language of {formula}: they differ on "
            f"the trajectory {result.describe_counterexample()}; it is not composed",
            query=str(query),
        )
    proof = Proof(True, result.states_searched, prod_lang.n_states, spec_lang.n_states)
    served = tuple(sorted(set(solution.served), key=lambda s: str(_ref(s[1]))))
    spec = str(formula) if text is None else text
    return SpecPlan(spec, str(formula), world_id, query, served, proof)


def _not_covered(planner: _Planner, root: SpecNode) -> SpecNotCoveredError:
    missing: list[dict[str, Any]] = []
    texts: list[str] = []
    for node in planner.uncovered(root):
        texts.append(str(node.formula))
        lang = planner.language(node.formula)
        closest = planner.catalog.closest(lang, _predicates(node.formula))
        implies = [c for c, r in closest if r == "implies"][:MAX_CLOSEST]
        implied = [c for c, r in closest if r == "implied_by"][:MAX_CLOSEST]
        missing.append(
            {
                "formula": str(node.formula),
                "kind": "subformula",
                "implies_it": [{"skill": c.label, "spec": c.spec} for c in implies],
                "implied_by_it": [{"skill": c.label, "spec": c.spec} for c in implied],
            }
        )
    names = "; ".join(texts)
    return SpecNotCoveredError(
        f"no combination of stored skills has the language of {root.formula}: no skill for "
        f"{names} (train one; `uncovered` lists the closest stored specs)",
        spec=str(root.formula),
        mode="boolean",
        uncovered=missing,
    )


__all__ = [
    "Candidate",
    "Catalog",
    "Proof",
    "SpecNode",
    "SpecPlan",
    "plan_composition",
    "split_spec",
]
