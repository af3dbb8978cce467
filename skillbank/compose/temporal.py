"""Temporal composition: a new spec served state by state along its own automaton.

Composition by specification (:mod:`skillbank.compose.by_spec`) answers a spec only when it is
a Boolean combination of stored specs. :func:`plan_temporal` serves any spec whose automaton
can be walked with stored skills, state by state (theory sec. 9):

* **Exact reuse.** State ``q`` of the spec's FSPA has a residual language (what remains to be
  satisfied from ``q``, with whether ``q`` accepts: :func:`~skillbank.automata.residual.
  residual_fingerprint`). A stored version with a state of the same residual has, at that
  state, the critic of exactly the task that remains, and serves ``q`` (confirmed by an exact
  equivalence check, not by the hash alone).
* **Options.** Elsewhere the policy pursues a guard that leaves ``q`` towards acceptance, with
  stored skills looked up by language: first one for ``L U g`` (``L`` the guard that stays in
  ``q``, ``g`` the guard taken: reaching ``g`` while never leaving ``q`` another way, the exact
  one-step task), else one for ``F c`` per DNF clause ``c`` of ``g`` (its actionable positive
  literals), else, for a conjunctive clause, the ``F p`` skills of its parts combined by
  ``min`` (a declared heuristic: ``F a & F b`` never makes both hold at once; used only at a
  state that no other option serves, since parts that never hold together draw the agent to
  a point between them). The stored
  ``F t`` skills of the positive literals of the guard to the trap are kept as critics to
  stay away from.
* **The plan.** Value iteration over the automaton's states with a factor ``rho`` per option
  (``W(final) = 1``, ``W(q) = max_options rho W(target)``, ``W(trap) = 0``) weighs each option
  by how close its target is to acceptance; the policy chooses among options online by
  ``W(target) Q_option(s, a) - lambda max_t Q_t(s, a)`` (:mod:`skillbank.runtime.temporal`).

The plan says, state by state, which states are exact and which are options: exact states
carry the stored critic's guarantee, option states are validated only. Nothing here touches a
database: the registry supplies stored skills through the :class:`~skillbank.compose.by_spec.
Catalog`.
"""

from __future__ import annotations

import functools
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol

from skillbank import budget
from skillbank.automata.fspa import FSPA, to_fspa
from skillbank.automata.guards import Clause
from skillbank.automata.language import Language, equivalent, fingerprint, language_of
from skillbank.automata.residual import residual, residual_fingerprints
from skillbank.compose.by_spec import MAX_CLOSEST, Candidate, Catalog
from skillbank.errors import ConfigError, SpecNotCoveredError
from skillbank.spec import ast
from skillbank.spec.signature import StateSignature

#: The plan's factor per option (value iteration over the automaton).
RHO = 0.9
#: Weight of the critics of the trap's predicates in an option's choice.
AVOID_WEIGHT = 0.5
#: Distinct stored versions one temporal composition may use.
MAX_TEMPORAL_COMPONENTS = 12


class TemporalCatalog(Catalog, Protocol):
    """A :class:`~skillbank.compose.by_spec.Catalog` that also finds stored automaton states
    by residual fingerprint."""

    def residuals(
        self, fingerprints: Collection[str]
    ) -> Mapping[str, Sequence[tuple[Candidate, int]]]:
        """The live versions with a state of one of these residual fingerprints, by
        fingerprint, each with that state."""
        ...


StateKind = Literal["exact", "option", "final", "trap", "unserved"]
TermKind = Literal["exact", "until", "reach", "parts", "stay"]


@dataclass(frozen=True)
class Term:
    """One way of acting at a spec state: the ``min`` of the critics in ``serve`` (component
    index, component state), times ``weight``, less ``avoid_weight`` times the ``max`` of the
    critics in ``avoid``. ``target`` is the spec state the option heads for (``None``: exact)."""

    kind: TermKind
    serve: tuple[tuple[int, int], ...]
    weight: float = 1.0
    target: int | None = None
    guard: str = ""
    avoid: tuple[tuple[int, int], ...] = ()
    avoid_weight: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The term as the policy bundle and the plan record it."""
        return {
            "kind": self.kind,
            "serve": [list(p) for p in self.serve],
            "weight": self.weight,
            "target": self.target,
            "guard": self.guard,
            "avoid": [list(p) for p in self.avoid],
            "avoid_weight": self.avoid_weight,
        }


@dataclass(frozen=True)
class StatePlan:
    """How one state of the spec's FSPA is served."""

    state: int
    kind: StateKind
    residual: str
    accepting: bool
    terms: tuple[Term, ...] = ()
    plan_value: float = 0.0
    note: str = ""

    @property
    def guarantee(self) -> str:
        """What the composition may claim at this state."""
        if self.kind == "exact":
            return "exact: a stored critic of this state's residual language"
        if self.kind == "option":
            return "validated only: options chosen by the plan"
        if self.kind in ("final", "trap"):
            return "none needed: nothing can change from here"
        return "none: no stored skill serves this state"


@dataclass(frozen=True)
class TemporalPlan:
    """The per-state choice of a temporal composition, over ``components`` (stored versions)."""

    spec: str
    canonical_spec: str
    world_id: str
    fspa: FSPA = field(repr=False)
    components: tuple[Candidate, ...]
    states: tuple[StatePlan, ...]
    rho: float = RHO
    avoid_weight: float = AVOID_WEIGHT

    def counts(self) -> dict[str, int]:
        """States per kind."""
        out = {k: 0 for k in ("exact", "option", "final", "trap", "unserved")}
        for s in self.states:
            out[s.kind] += 1
        return out

    def query_text(self) -> str:
        """The components as a query (``a@1 | b@2``): what the composition pins."""
        return " | ".join(c.label for c in self.components)

    def to_dict(self) -> dict[str, Any]:
        """What a temporal composition records (``by_spec``) and a dry run returns."""
        return {
            "mode": "temporal",
            "spec": self.spec,
            "canonical_spec": self.canonical_spec,
            "world": self.world_id,
            "query": self.query_text(),
            "skills": [
                {"skill": c.name, "version": c.version, "spec": c.spec} for c in self.components
            ],
            "counts": self.counts(),
            "rho": self.rho,
            "avoid_weight": self.avoid_weight,
            "states": [
                {
                    "state": s.state,
                    "kind": s.kind,
                    "accepting": s.accepting,
                    "residual": s.residual,
                    "guarantee": s.guarantee,
                    "plan_value": s.plan_value,
                    "note": s.note,
                    "terms": [
                        {**t.to_dict(), "skills": [self.components[i].label for i, _ in t.serve]}
                        for t in s.terms
                    ],
                }
                for s in self.states
            ],
            "guarantee": (
                "exact where a state is exact (the stored critic's task is the state's "
                "residual task); validated only at option states"
            ),
        }

    def runtime_doc(self) -> dict[str, Any]:
        """The part of a policy bundle that the runtime follows (:mod:`skillbank.runtime.
        temporal`): the spec's FSPA and every state's terms."""
        return {
            "spec": self.spec,
            "fspa": self.fspa.to_json(),
            "states": [
                {"state": s.state, "kind": s.kind, "terms": [t.to_dict() for t in s.terms]}
                for s in self.states
            ],
        }


# -- formulas of guards -----------------------------------------------------------------------
def _literal(atom: ast.AtomicFormula, positive: bool) -> ast.Formula:
    return atom if positive else ast.Not(atom)


def _conj(parts: Sequence[ast.Formula]) -> ast.Formula:
    """``parts`` joined by ``&`` (true when there are none)."""
    return functools.reduce(ast.And, parts[1:], parts[0]) if parts else ast.TrueF()


def _disj(parts: Sequence[ast.Formula]) -> ast.Formula:
    """``parts`` joined by ``|`` (false when there are none)."""
    return functools.reduce(ast.Or, parts[1:], parts[0]) if parts else ast.FalseF()


def _dnf_formula(clauses: Sequence[Clause], atoms: Sequence[ast.AtomicFormula]) -> ast.Formula:
    return _disj([_conj([_literal(atoms[i], pos) for i, pos in c]) for c in clauses])


class _Lookup:
    """Stored versions by the language of formulas, each formula looked up once."""

    def __init__(self, signature: StateSignature, catalog: Catalog) -> None:
        self.signature = signature
        self.catalog = catalog
        self.found: dict[str, Candidate | None] = {}
        self.languages: dict[str, Language] = {}

    def language(self, formula: ast.Formula) -> Language:
        text = str(formula)
        if text not in self.languages:
            self.languages[text] = language_of(to_fspa(formula, self.signature))
        return self.languages[text]

    def resolve(self, formulas: Sequence[ast.Formula]) -> None:
        """Look every new formula up in one catalog call."""
        new = {str(f): f for f in formulas if str(f) not in self.found}
        if not new:
            return
        prints: dict[str, list[str]] = {}
        for text, f in new.items():
            budget.check_time()
            prints.setdefault(fingerprint(self.language(f)), []).append(text)
            self.found[text] = None
        stored = self.catalog.equivalent(set(prints))
        for fp, texts in prints.items():
            for c in sorted(stored.get(fp, ()), key=lambda c: -c.version_id):
                if all(equivalent(c.language, self.languages[t]).holds for t in texts):
                    for t in texts:
                        self.found[t] = c
                    break

    def get(self, formula: ast.Formula) -> Candidate | None:
        return self.found.get(str(formula))


@dataclass
class _Edges:
    """The guards out of one state: to itself, to the trap, and to every other state."""

    stay: tuple[Clause, ...]
    trap: tuple[Clause, ...]
    out: dict[int, tuple[Clause, ...]]


def _edges(fspa: FSPA, q: int) -> _Edges:
    stay: tuple[Clause, ...] = ()
    trap: tuple[Clause, ...] = ()
    out: dict[int, tuple[Clause, ...]] = {}
    for e in fspa.edges:
        if e.src != q:
            continue
        if e.dst == q:
            stay = e.guard.clauses
        elif e.dst == fspa.trap:
            trap = e.guard.clauses
        else:
            out[e.dst] = e.guard.clauses
    return _Edges(stay, trap, out)


class _Planner:
    def __init__(
        self, fspa: FSPA, catalog: TemporalCatalog, rho: float, avoid_weight: float
    ) -> None:
        self.fspa = fspa
        self.catalog = catalog
        self.lookup = _Lookup(fspa.signature, catalog)
        self.rho = rho
        self.avoid_weight = avoid_weight
        self.components: list[Candidate] = []
        self.index: dict[int, int] = {}  # version id -> component index
        self.fspas: dict[int, FSPA] = {}

    def component(self, c: Candidate) -> int:
        if c.version_id not in self.index:
            self.index[c.version_id] = len(self.components)
            self.components.append(c)
        return self.index[c.version_id]

    def stored_fspa(self, c: Candidate) -> FSPA:
        if c.version_id not in self.fspas:
            self.fspas[c.version_id] = self.catalog.fspa(c)
        return self.fspas[c.version_id]

    # -- exact reuse --------------------------------------------------------------------------
    def exact(self, lang: Language, prints: Sequence[str]) -> dict[int, tuple[Candidate, int]]:
        """States served by a stored state with the same residual (confirmed exactly)."""
        # terminal states' residuals (true, false) are shared by most stored versions: not asked
        working = {prints[q] for q in self.fspa.non_terminal_states()}
        stored = self.catalog.residuals(working)
        out: dict[int, tuple[Candidate, int]] = {}
        for q, fp in enumerate(prints):
            if q in self.fspa.final or q == self.fspa.trap:
                continue
            mine = residual(lang, q)
            for c, state in sorted(stored.get(fp, ()), key=lambda m: -m[0].version_id):
                budget.check_time()
                theirs = residual(language_of(self.stored_fspa(c)), state)
                if equivalent(mine, theirs).holds:
                    out[q] = (c, state)
                    break
        return out

    # -- options ------------------------------------------------------------------------------
    def option_formulas(self, q: int, edges: _Edges) -> list[ast.Formula]:
        atoms = self.fspa.atom_formulas
        stay = _dnf_formula(edges.stay, atoms)
        out: list[ast.Formula] = [ast.Until(stay, self.exits(edges))]
        for clauses in edges.out.values():
            out.append(ast.Until(stay, _dnf_formula(clauses, atoms)))
            for clause in clauses:
                pos = self.positives(clause)
                if pos:
                    out.append(ast.Eventually(_conj([atoms[i] for i in pos])))
                    out.extend(ast.Eventually(atoms[i]) for i in pos)
        for clause in edges.trap:
            out.extend(ast.Eventually(atoms[i]) for i in self.positives(clause))
        return out

    def exits(self, edges: _Edges) -> ast.Formula:
        """The guard of leaving a state other than to the trap."""
        clauses = [c for dst in sorted(edges.out) for c in edges.out[dst]]
        return _dnf_formula(clauses, self.fspa.atom_formulas)

    def avoid(
        self, edges: _Edges, pursued: Sequence[int], back: Sequence[Clause] = ()
    ) -> tuple[tuple[int, int], ...]:
        """The ``F t`` critics (component, state) to stay away from while pursuing the
        predicates ``pursued``: the positive literals of the trap's clauses and of the clauses
        ``back`` to earlier states, less the pursued ones (a trap clause ``g & r`` forbids
        reaching ``g`` on ``r``, not reaching ``g``)."""
        out: list[tuple[int, int]] = []
        for clause in (*edges.trap, *back):
            for i in self.positives(clause):
                c = (
                    None
                    if i in pursued
                    else self.lookup.get(ast.Eventually(self.fspa.atom_formulas[i]))
                )
                pair = None if c is None else (self.component(c), self.stored_fspa(c).initial)
                if pair is not None and pair not in out:
                    out.append(pair)
        return tuple(out)

    def positives(self, clause: Clause) -> list[int]:
        return [i for i, pos in clause if pos and self.fspa.actionable[i]]

    def options(
        self, q: int, edges: _Edges, values: Sequence[float], forward: bool = True
    ) -> list[Term]:
        """Every option out of ``q`` that stored skills serve, each weighted by its target;
        with ``forward``, only those towards a state the plan values above ``q`` (an option
        back to an earlier state would undo progress: reaching ``r`` in ``F(g & (!r U b))``
        after ``g`` leads back to the start)."""
        atoms = self.fspa.atom_formulas
        stay = _dnf_formula(edges.stay, atoms)
        back = [
            c
            for d, cs in edges.out.items()
            if forward and values[d] <= values[q] and d != q
            for c in cs
        ]
        avoid = self.avoid(edges, (), back)
        terms: list[Term] = []
        if self.fspa.is_accepting(q) and avoid:
            # the episode may end here: staying away from the trap is worth acting for
            terms.append(Term("stay", (), 1.0, q, "", tuple(avoid), self.avoid_weight))
        # leaving q by any exit but the trap, as one stored task: it serves every exit (at
        # the weight of the worst), and the heuristic reach options are then not needed
        leave = self.lookup.get(ast.Until(stay, self.exits(edges)))
        worst = min((values[d] for d in edges.out), default=0.0)
        if leave is not None and worst > 0 and len(edges.out) > 1:
            best = max(edges.out, key=lambda d: values[d])
            serve = ((self.component(leave), self.stored_fspa(leave).initial),)
            terms.append(Term("until", serve, self.rho * worst, best, str(self.exits(edges))))
            return terms
        for dst, clauses in sorted(edges.out.items()):
            weight = self.rho * values[dst]
            if weight <= 0 or (forward and values[dst] <= values[q]):
                continue
            guard = _dnf_formula(clauses, atoms)
            until = self.lookup.get(ast.Until(stay, guard))
            if until is not None:
                serve = ((self.component(until), self.stored_fspa(until).initial),)
                terms.append(Term("until", serve, weight, dst, str(guard)))
                continue
            for clause in clauses:
                avoided = self.avoid(edges, self.positives(clause), back)
                term = self.reach(clause, weight, dst, avoided)
                if term is not None:
                    terms.append(term)
        # the min of parts' critics is a heuristic of last resort: where the parts can never
        # hold together (disjoint regions) it draws the agent to a point between them
        sound = [t for t in terms if t.kind != "parts"]
        return sound if any(t.kind != "stay" for t in sound) else terms

    def reach(
        self, clause: Clause, weight: float, dst: int, avoid: tuple[tuple[int, int], ...]
    ) -> Term | None:
        atoms = self.fspa.atom_formulas
        pos = self.positives(clause)
        if not pos:
            return None
        text = str(_conj([_literal(atoms[i], p) for i, p in clause]))
        whole = self.lookup.get(ast.Eventually(_conj([atoms[i] for i in pos])))
        if whole is not None:
            one = ((self.component(whole), self.stored_fspa(whole).initial),)
            return Term("reach", one, weight, dst, text, avoid, self.avoid_weight)
        parts = [self.lookup.get(ast.Eventually(atoms[i])) for i in pos]
        if len(pos) < 2 or any(p is None for p in parts):
            return None
        serve = tuple((self.component(p), self.stored_fspa(p).initial) for p in parts if p)
        return Term("parts", serve, weight, dst, text, avoid, self.avoid_weight)


def _plan_values(
    fspa: FSPA, servable: dict[int, set[int]], exact: set[int], rho: float
) -> list[float]:
    """``W(q)``: 1 at accepting states (an episode may end there), else ``max rho W(target)``
    over a state's servable edges; 0 at the trap and where no edge is served (value iteration
    to its fixed point). An exact state's edges are all servable: it is worth ``rho`` to the
    power of its fewest guards to acceptance."""
    n = fspa.n_states
    values = [1.0 if fspa.is_accepting(q) and q != fspa.trap else 0.0 for q in range(n)]
    for _ in range(n + 1):
        changed = False
        for q in range(n):
            if q in fspa.final or q == fspa.trap:
                continue
            targets = servable.get(q, set())
            best = max((rho * values[t] for t in targets), default=0.0)
            if best > values[q] + 1e-12:
                values[q] = best
                changed = True
        if not changed:
            break
    for q in exact:
        values[q] = max(values[q], 1e-6)
    return values


def _all_edges(fspa: FSPA) -> dict[int, set[int]]:
    out: dict[int, set[int]] = {}
    for e in fspa.edges:
        if e.dst != e.src and e.dst != fspa.trap:
            out.setdefault(e.src, set()).add(e.dst)
    return out


def check_actionable(fspa: FSPA) -> None:
    """Refuse a spec with no predicate the agent can make true (nothing could be pursued)."""
    if not any(fspa.actionable):
        raise ConfigError(
            f"{fspa.formula_text} uses only predicates the agent cannot make true "
            f"({', '.join(fspa.atoms)}): no skill can pursue it"
        )


def plan_temporal(
    formula: ast.Formula,
    signature: StateSignature,
    world_id: str,
    catalog: TemporalCatalog,
    text: str | None = None,
    rho: float = RHO,
    avoid_weight: float = AVOID_WEIGHT,
) -> TemporalPlan:
    """Serve ``formula`` state by state with stored skills (see the module docstring);
    :class:`SpecNotCoveredError` when its start cannot reach acceptance through served
    states. Bounded by the current work budget."""
    fspa = to_fspa(formula, signature)
    check_actionable(fspa)
    lang = language_of(fspa)
    prints = residual_fingerprints(lang)
    planner = _Planner(fspa, catalog, rho, avoid_weight)
    exact = planner.exact(lang, prints)
    edges = {q: _edges(fspa, q) for q in range(fspa.n_states)}
    todo = [q for q in fspa.non_terminal_states() if q not in exact]
    planner.lookup.resolve([f for q in todo for f in planner.option_formulas(q, edges[q])])
    # which edges an option serves: value iteration over them, then the terms with weights
    servable: dict[int, set[int]] = {q: set() for q in range(fspa.n_states)}
    every = _all_edges(fspa)
    for q in exact:
        servable[q] = every.get(q, set())
    probe = [1.0] * fspa.n_states
    for q in todo:
        terms = planner.options(q, edges[q], probe, forward=False)
        servable[q] = {t.target for t in terms if t.target is not None and t.target != q}
    values = _plan_values(fspa, servable, set(exact), rho)
    planned = [
        _state_plan(planner, q, prints[q], lang, exact, edges[q], values)
        for q in range(fspa.n_states)
    ]
    components, states = _compact(planner.components, planned)
    plan = TemporalPlan(
        str(formula) if text is None else text,
        str(formula),
        world_id,
        fspa,
        components,
        states,
        rho,
        avoid_weight,
    )
    start = states[fspa.initial]
    if start.kind not in ("exact", "final") and values[fspa.initial] <= 0:
        raise _not_covered(plan, planner, edges)
    if len(plan.components) > MAX_TEMPORAL_COMPONENTS:
        raise ConfigError(
            f"the plan uses {len(plan.components)} stored versions; at most "
            f"{MAX_TEMPORAL_COMPONENTS} per temporal composition"
        )
    return plan


def _state_plan(
    planner: _Planner,
    q: int,
    fp: str,
    lang: Language,
    exact: dict[int, tuple[Candidate, int]],
    edges: _Edges,
    values: Sequence[float],
) -> StatePlan:
    fspa = planner.fspa
    accepting = bool(lang.accepting[q])
    if q in fspa.final:
        return StatePlan(q, "final", fp, accepting, plan_value=1.0)
    if q == fspa.trap:
        return StatePlan(q, "trap", fp, accepting)
    if q in exact:
        c, state = exact[q]
        term = Term("exact", ((planner.component(c), state),), 1.0)
        note = f"{c.label} at its state {state}"
        return StatePlan(q, "exact", fp, accepting, (term,), values[q], note)
    terms = tuple(planner.options(q, edges, values))
    if not terms:
        return StatePlan(q, "unserved", fp, accepting, note="no stored skill makes a guard true")
    return StatePlan(q, "option", fp, accepting, terms, values[q])


def _compact(
    components: Sequence[Candidate], states: Sequence[StatePlan]
) -> tuple[tuple[Candidate, ...], tuple[StatePlan, ...]]:
    """Only the components some term uses, numbered in order of first use."""
    order: dict[int, int] = {}
    for s in states:
        for t in s.terms:
            for i, _ in (*t.serve, *t.avoid):
                order.setdefault(i, len(order))

    def pairs(ps: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
        return tuple((order[i], q) for i, q in ps)

    out = [
        replace(
            s, terms=tuple(replace(t, serve=pairs(t.serve), avoid=pairs(t.avoid)) for t in s.terms)
        )
        for s in states
    ]
    kept = tuple(components[i] for i in sorted(order, key=order.__getitem__))
    return kept, tuple(out)


def _not_covered(plan: TemporalPlan, planner: _Planner, edges: dict[int, _Edges]) -> Exception:
    """The pieces no stored skill serves: per state that cannot reach acceptance, the ``F``
    of each guard out of it that no stored skill makes true, fewest predicates first, leaving
    out a piece whose predicates include a listed one's (once that one is trained, the parts'
    heuristic serves the larger guard)."""
    fspa = plan.fspa
    atoms = fspa.atom_formulas
    wanted: dict[frozenset[int], tuple[int, int]] = {}
    for s in plan.states:
        if s.kind not in ("unserved", "option") or s.plan_value > 0:
            continue
        for dst, clauses in sorted(edges[s.state].out.items()):
            for clause in clauses:
                pos = frozenset(planner.positives(clause))
                piece = ast.Eventually(_conj([atoms[i] for i in sorted(pos)]))
                if pos and planner.lookup.get(piece) is None:
                    wanted.setdefault(pos, (s.state, dst))
    chosen: list[frozenset[int]] = []
    for pos in sorted(wanted, key=lambda p: (len(p), sorted(p))):
        if not any(c <= pos for c in chosen):
            chosen.append(pos)
    missing = [
        _missing_piece(
            planner, ast.Eventually(_conj([atoms[i] for i in sorted(pos)])), *wanted[pos]
        )
        for pos in chosen
    ]
    names = "; ".join(m["formula"] for m in missing) or "a guard the agent can make true"
    return SpecNotCoveredError(
        f"no stored skills serve {plan.canonical_spec} along its automaton: no skill for "
        f"{names} (train one; `uncovered` lists the closest stored specs)",
        spec=plan.canonical_spec,
        mode="temporal",
        uncovered=missing,
    )


def _missing_piece(planner: _Planner, piece: ast.Formula, state: int, dst: int) -> dict[str, Any]:
    lang = planner.lookup.language(piece)
    preds = sorted({a.name for a in ast.atoms(piece) if isinstance(a, ast.Atom)})
    closest = planner.catalog.closest(lang, preds)
    implies = [c for c, r in closest if r == "implies"][:MAX_CLOSEST]
    implied = [c for c, r in closest if r == "implied_by"][:MAX_CLOSEST]
    return {
        "formula": str(piece),
        "kind": "guard",
        "state": state,
        "target": dst,
        "implies_it": [{"skill": c.label, "spec": c.spec} for c in implies],
        "implied_by_it": [{"skill": c.label, "spec": c.spec} for c in implied],
    }


__all__ = [
    "AVOID_WEIGHT",
    "RHO",
    "StatePlan",
    "TemporalCatalog",
    "TemporalPlan",
    "Term",
    "check_actionable",
    "plan_temporal",
]
