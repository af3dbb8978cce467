"""Canonical JSON and DOT forms of an FSPA, and the validating reader.

The JSON document (``schema_version`` 1)::

    {"schema_version": 1, "kind": "fspa", "spec": "F r & F g", "signature": {...},
     "atoms": [{"index": 0, "text": "g", "actionable": true}, ...],
     "n_states": 4, "initial": 0,
     "states": [{"id": 0, "initial": true, "accepting": false, "final": false, "trap": false,
                 "progress": "g | r"}, ...],
     "edges": [{"src": 0, "dst": 1, "guard": "g & !r", "dnf": [[[0, true], [1, false]]],
                "table": "0x2"}, ...]}

``table`` is the guard's truth table as hex (bit ``v`` = value under valuation ``v``, bit ``i``
of ``v`` = atom ``i``); ``dnf`` is its minimal DNF, literals as ``[atom index, positive]``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from skillbank import budget
from skillbank.automata.fspa import FSPA, Edge, ast_text, check_guard_work
from skillbank.automata.guards import Guard, dnf_table, format_dnf, full_table
from skillbank.automata.product import ProductFSPA
from skillbank.automata.translate import MAX_ATOMS, DFACore
from skillbank.errors import AutomatonError, SkillbankError
from skillbank.spec import ast
from skillbank.spec.parser import parse
from skillbank.spec.signature import StateSignature

SCHEMA_VERSION = 1
_TOP_KEYS = {"schema_version", "kind", "spec", "signature", "atoms", "n_states", "initial"}
_TOP_KEYS |= {"states", "edges"}


def fspa_to_json(fspa: FSPA) -> dict[str, Any]:
    """The canonical document: states in id order, edges in (src, dst) order."""
    states = []
    for q in range(fspa.n_states):
        states.append(
            {
                "id": q,
                "initial": q == fspa.initial,
                "accepting": q in fspa.accepting,
                "final": q in fspa.final,
                "trap": q == fspa.trap,
                "progress": format_dnf(fspa.D(q), fspa.atoms),
            }
        )
    edges = [
        {
            "src": e.src,
            "dst": e.dst,
            "guard": e.guard.text(fspa.atoms),
            "dnf": [[[a, p] for a, p in clause] for clause in e.guard.clauses],
            "table": hex(e.guard.table),
        }
        for e in fspa.edges
    ]
    return {
        "schema_version": SCHEMA_VERSION,
        "kind": "fspa",
        "spec": fspa.formula_text,
        "signature": fspa.signature.to_dict(),
        "atoms": atoms_json(fspa.signature, fspa.atom_formulas),
        "n_states": fspa.n_states,
        "initial": fspa.initial,
        "states": states,
        "edges": edges,
    }


def atoms_json(
    signature: StateSignature, atom_formulas: tuple[ast.AtomicFormula, ...]
) -> list[dict[str, Any]]:
    """The ``atoms`` of a document: index, printed text and the signature's actionable flag."""
    return [
        {"index": i, "text": ast_text(a), "actionable": signature.is_actionable(a)}
        for i, a in enumerate(atom_formulas)
    ]


#: What of a document the translated core decides: spec, atoms, states, accepting states and
#: each edge's truth table (not the guards' DNFs and texts, nor the derived flags).
Outline = tuple[object, object, object, list[tuple[object, object, object]], list[object]]


def fspa_outline(data: Any) -> Outline | None:
    """The outline of an FSPA document, or None when it has not even that shape."""
    try:
        edges = sorted((e["src"], e["dst"], e["table"]) for e in data["edges"])
        accepting = sorted(s["id"] for s in data["states"] if s["accepting"] is True)
        return (data["spec"], data["atoms"], data["n_states"], edges, accepting)
    except (KeyError, TypeError, ValueError):
        return None


def core_outline(spec: str, atoms: list[dict[str, Any]], core: DFACore) -> Outline:
    """The outline the document of an FSPA with this spec, atoms and core has."""
    edges: list[tuple[object, object, object]] = sorted(
        (q, dst, hex(table)) for q, out in enumerate(core.transitions) for dst, table in out
    )
    accepting: list[object] = list(sorted(core.accepting))
    return (spec, atoms, core.n_states, edges, accepting)


def _fail(message: str) -> AutomatonError:
    return AutomatonError(f"invalid FSPA document: {message}")


def _int(value: object, what: str, low: int, high: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise _fail(f"{what} must be an integer in {low}..{high}, got {value!r}")
    return value


def _bool(value: object, what: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(f"{what} must be true or false, got {value!r}")
    return value


def _get(doc: Mapping[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if key not in doc:
        raise _fail(f"{where} lacks {key!r}")
    value = doc[key]
    if not isinstance(value, kind):
        raise _fail(f"{where}[{key!r}] has the wrong type {type(value).__name__}")
    return value


def fspa_from_json(data: Any, signature: StateSignature | None = None) -> FSPA:
    """Validate a document and rebuild the FSPA.

    Checks types and ranges, that the atoms are the spec's, that every state's guards are
    pairwise disjoint and cover every valuation (deterministic, complete), that each DNF is the
    function of its truth table, and that the state flags agree with the edges.

    :param signature: if given, the document's signature must equal it.
    :raises AutomatonError: anything malformed or inconsistent.
    :raises WorkLimitError: an automaton beyond the current work budget.
    """
    if not isinstance(data, Mapping):
        raise _fail(f"expected a JSON object, got {type(data).__name__}")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise _fail(f"unknown keys {sorted(map(str, unknown))}")
    if data.get("schema_version") != SCHEMA_VERSION:
        raise _fail(
            f"unsupported schema_version {data.get('schema_version')!r} (expected {SCHEMA_VERSION})"
        )
    if data.get("kind") != "fspa":
        raise _fail(f"kind must be 'fspa', got {data.get('kind')!r}")
    sig = _signature(data, signature)
    formula, atom_formulas = _spec_atoms(data, sig)
    n_atoms = len(atom_formulas)
    n_states = _int(data.get("n_states"), "n_states", 1, 1 << 20)
    budget.check_size("automaton_states", n_states)
    _int(data.get("initial"), "initial", 0, 0)
    raw_edges = _get(data, "edges", list, "document")
    check_guard_work(len(raw_edges), n_states, n_atoms)
    edges = _edges(raw_edges, n_states, n_atoms)
    core = _core(edges, n_states, n_atoms, _get(data, "states", list, "document"))
    fspa = FSPA(sig, str(formula), atom_formulas, core, tuple(edges))
    _check_flags(fspa, data["states"])
    return fspa


def _signature(data: Mapping[str, Any], given: StateSignature | None) -> StateSignature:
    raw = _get(data, "signature", Mapping, "document")
    if given is not None and _same_document(raw, given.to_dict()):
        return given  # the given signature's very document: nothing to parse again
    try:
        sig = StateSignature.from_dict(raw)
    except SkillbankError as exc:
        raise _fail(f"bad signature: {exc}") from None
    if given is not None and given != sig:
        raise AutomatonError("the FSPA document was built for a different state signature")
    return sig


def _same_document(raw: Mapping[str, Any], canonical: dict[str, Any]) -> bool:
    """Whether ``raw`` is ``canonical`` as JSON, up to the order of keys (which a signature's
    reading ignores) and with JSON's types (``1`` is not ``true`` nor ``1.0``); anything that
    is not JSON is not."""
    try:
        return json.dumps(raw, sort_keys=True) == json.dumps(canonical, sort_keys=True)
    except (TypeError, ValueError):
        return False


def _spec_atoms(
    data: Mapping[str, Any], sig: StateSignature
) -> tuple[ast.Formula, tuple[ast.AtomicFormula, ...]]:
    spec = _get(data, "spec", str, "document")
    try:
        formula = parse(spec, sig)
    except SkillbankError as exc:
        raise _fail(f"the spec does not parse against the signature: {exc}") from None
    atom_formulas = ast.atoms(formula)
    if len(atom_formulas) > MAX_ATOMS:
        raise _fail(f"{len(atom_formulas)} atoms; at most {MAX_ATOMS} are supported")
    raw_atoms = _get(data, "atoms", list, "document")
    expected = atoms_json(sig, atom_formulas)
    if raw_atoms != expected:
        raise _fail(
            f"atoms {json.dumps(raw_atoms)} are not the spec's atoms {json.dumps(expected)} "
            "(sorted by text, with the signature's actionable flags)"
        )
    return formula, atom_formulas


def _edges(raw: list[Any], n_states: int, n_atoms: int) -> list[Edge]:
    edges: list[Edge] = []
    seen: set[tuple[int, int]] = set()
    for k, item in enumerate(raw):
        budget.check_time()
        where = f"edges[{k}]"
        if not isinstance(item, Mapping) or set(item) != {"src", "dst", "guard", "dnf", "table"}:
            raise _fail(f"{where} must have exactly src, dst, guard, dnf, table")
        src = _int(item["src"], f"{where}.src", 0, n_states - 1)
        dst = _int(item["dst"], f"{where}.dst", 0, n_states - 1)
        if (src, dst) in seen:
            raise _fail(f"two edges {src} -> {dst}")
        seen.add((src, dst))
        table = _table(item["table"], where, n_atoms)
        clauses = _dnf(item["dnf"], where, n_atoms)
        if dnf_table(clauses, n_atoms) != table:
            raise _fail(f"{where}: the DNF is not the function of the truth table")
        if table == 0:
            raise _fail(f"{where}: the guard is unsatisfiable (an edge that is never taken)")
        guard = Guard(table, clauses)
        if not isinstance(item["guard"], str):
            raise _fail(f"{where}.guard must be text")
        edges.append(Edge(src, dst, guard))
    return sorted(edges, key=lambda e: (e.src, e.dst))


def _table(value: object, where: str, n_atoms: int) -> int:
    if not isinstance(value, str) or not value.startswith("0x"):
        raise _fail(f"{where}.table must be a hex string like '0x2', got {value!r}")
    try:
        table = int(value, 16)
    except ValueError:
        raise _fail(f"{where}.table {value!r} is not hexadecimal") from None
    if table > full_table(n_atoms):
        raise _fail(f"{where}.table has bits beyond the {1 << n_atoms} valuations")
    return table


def _dnf(value: object, where: str, n_atoms: int) -> tuple[tuple[tuple[int, bool], ...], ...]:
    if not isinstance(value, list):
        raise _fail(f"{where}.dnf must be a list of clauses")
    clauses = []
    for clause in value:
        if not isinstance(clause, list):
            raise _fail(f"{where}.dnf clauses must be lists of [atom, positive]")
        lits = []
        for lit in clause:
            if not isinstance(lit, list) or len(lit) != 2:
                raise _fail(f"{where}.dnf literal {lit!r} must be [atom index, positive]")
            lits.append(
                (
                    _int(lit[0], f"{where} literal atom", 0, n_atoms - 1),
                    _bool(lit[1], f"{where} literal sign"),
                )
            )
        clauses.append(tuple(lits))
    return tuple(clauses)


def _core(edges: list[Edge], n_states: int, n_atoms: int, states: list[Any]) -> DFACore:
    full = full_table(n_atoms)
    by_src: list[list[tuple[int, int]]] = [[] for _ in range(n_states)]
    for e in edges:
        by_src[e.src].append((e.dst, e.guard.table))
    for q, out in enumerate(by_src):
        covered = 0
        for dst, table in out:
            if covered & table:
                raise _fail(f"state {q}: the guard to {dst} overlaps another (not deterministic)")
            covered |= table
        if covered != full:
            raise _fail(f"state {q}: its guards do not cover every valuation (not complete)")
    if len(states) != n_states:
        raise _fail(f"{len(states)} state entries for n_states = {n_states}")
    accepting = set()
    for q, entry in enumerate(states):
        if not isinstance(entry, Mapping):
            raise _fail(f"states[{q}] must be an object")
        if _get(entry, "id", int, f"states[{q}]") != q:
            raise _fail(f"states[{q}] has id {entry['id']!r}; ids must be 0..n_states-1 in order")
        if _bool(_get(entry, "accepting", bool, f"states[{q}]"), "accepting"):
            accepting.add(q)
    return DFACore(n_atoms, tuple(tuple(sorted(out)) for out in by_src), frozenset(accepting))


def _check_flags(fspa: FSPA, states: list[Any]) -> None:
    for q, entry in enumerate(states):
        expected = {
            "initial": q == fspa.initial,
            "final": q in fspa.final,
            "trap": q == fspa.trap,
        }
        for key, value in expected.items():
            if _get(entry, key, bool, f"states[{q}]") != value:
                raise _fail(f"states[{q}].{key} is {entry[key]}, but the edges make it {value}")


def _dot_escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace('"', '\\"')


def fspa_to_dot(fspa: FSPA) -> str:
    """Graphviz ``digraph``: accepting states double circles, the trap grey, guards as labels."""
    lines = [
        "digraph FSPA {",
        "  rankdir=LR;",
        f'  label="{_dot_escape(fspa.formula_text)}";',
        '  start [shape=point, label=""];',
        f"  start -> q{fspa.initial};",
    ]
    for q in range(fspa.n_states):
        shape = "doublecircle" if q in fspa.accepting else "circle"
        extra = ", style=filled, fillcolor=lightgrey" if q == fspa.trap else ""
        tag = " (final)" if q in fspa.final else " (trap)" if q == fspa.trap else ""
        lines.append(f'  q{q} [shape={shape}, label="{q}{tag}"{extra}];')
    for e in fspa.edges:
        label = _dot_escape(e.guard.text(fspa.atoms))
        lines.append(f'  q{e.src} -> q{e.dst} [label="{label}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def product_to_dot(p: ProductFSPA) -> str:
    """Graphviz ``digraph`` of a product: states labelled by their component tuples."""
    lines = [
        "digraph ProductFSPA {",
        "  rankdir=LR;",
        f'  label="{_dot_escape(str(p.acceptance))}";',
        '  start [shape=point, label=""];',
        f"  start -> q{p.initial};",
    ]
    edges: list[str] = []
    i = 0
    while i < p.n_states:  # successor_tables may materialise new states: iterate to a fixpoint
        for dst, table in sorted(p.successor_tables(i).items()):
            guard = Guard.from_table(table, len(p.atoms)).text(p.atoms)
            edges.append(f'  q{i} -> q{dst} [label="{_dot_escape(guard)}"];')
        i += 1
    for q in range(p.n_states):
        shape = "doublecircle" if p.is_accepting(q) else "circle"
        extra = ", style=filled, fillcolor=lightgrey" if p.is_trap(q) else ""
        label = "trap" if p.is_trap(q) else ",".join(map(str, p.component_states(q)))
        lines.append(f'  q{q} [shape={shape}, label="{q}: ({label})"{extra}];')
    lines += edges
    lines.append("}")
    return "\n".join(lines) + "\n"
