"""LTLf formula progression on the TLTL AST, and the residual formula of every FSPA state.

Progression (Bacchus & Kabanza; the LTLf form of De Giacomo & Vardi) rewrites a formula that
must hold at the current position of a trajectory into the formula the *rest* of the
trajectory must satisfy, once the current state's predicate values are known. Under the
finite-trace semantics of theory sec. 1 (``X`` strong), for a state ``v`` followed by a
non-empty rest ``w``::

    v w |= phi   iff   w |= progress(phi, v)          v |= phi   iff   accepts_last(phi, v)

with, on the AST (``a``, ``b`` formulas; ``P = progress(., v)``)::

    P(p) = v(p)          P(!a) = !P(a)         P(a & b) = P(a) & P(b)   (likewise |, ->)
    P(X a) = a           P(F a) = P(a) | F a   P(G a) = P(a) & G a
    P(a U b) = P(b) | (P(a) & a U b)           P(a T b) = (P(a) & F b) | a T b
    (a T b == F(a & X F b))

and ``accepts_last`` the same recursion on a one-state trajectory: ``X a`` and ``a T b`` are
false there, ``F a``, ``G a`` are ``a``, ``a U b`` is ``b``. Negation commutes with ``P``
because the rest is non-empty on both sides; the empty rest is ``accepts_last``'s business.

Every result is simplified (constants absorbed, ``&``/``|`` flattened, deduplicated, sorted
and absorbing, double negations and nested ``F F``/``G G`` removed), so that progression along
any word of a simple spec meets finitely many distinct formulas.

:func:`residual_formulas` progresses a spec along a shortest word to every state of its FSPA:
the residual formula of state ``q`` and ``q``'s acceptance. Its FSPA reads the *first state of
the rest* with its own initial state, so its language is the residual language of ``q``
(non-empty continuations) and ``q``'s acceptance is the empty continuation;
:func:`residual_fingerprint_of_formula` hashes the two exactly as
:func:`~skillbank.automata.residual.residual_fingerprint` does from the spec's automaton.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence

from skillbank import budget
from skillbank.automata.fspa import ast_text, to_fspa
from skillbank.automata.language import fingerprint, language_of
from skillbank.automata.residual import residual_hash
from skillbank.errors import AutomatonError
from skillbank.spec import ast
from skillbank.spec.signature import StateSignature

#: Truth of every atomic proposition in one state, keyed by its printed text (``FSPA.atoms``).
Valuation = Mapping[str, bool]

TRUE = ast.TrueF()
FALSE = ast.FalseF()


def _truth(atom: ast.AtomicFormula, valuation: Valuation) -> bool:
    text = ast_text(atom)
    try:
        return bool(valuation[text])
    except KeyError:
        raise AutomatonError(f"the valuation gives no truth value to {text!r}") from None


def progress(formula: ast.Formula, valuation: Valuation) -> ast.Formula:
    """The formula every non-empty rest of a trajectory must satisfy after a state with the
    truth values ``valuation`` (``v w |= formula`` iff ``w |= progress(formula, v)``),
    simplified.

    :raises AutomatonError: an atom of ``formula`` that ``valuation`` does not decide.
    """
    return simplify(_progress(formula, valuation))


def _progress(f: ast.Formula, v: Valuation) -> ast.Formula:
    if isinstance(f, ast.TrueF | ast.FalseF):
        return f
    if isinstance(f, ast.Atom | ast.Compare):
        return TRUE if _truth(f, v) else FALSE
    if isinstance(f, ast.Not):
        return ast.Not(_progress(f.operand, v))
    if isinstance(f, ast.And | ast.Or | ast.Implies):
        return type(f)(_progress(f.left, v), _progress(f.right, v))
    if isinstance(f, ast.Next):
        return f.operand
    if isinstance(f, ast.Eventually):
        return ast.Or(_progress(f.operand, v), f)
    if isinstance(f, ast.Always):
        return ast.And(_progress(f.operand, v), f)
    if isinstance(f, ast.Until):
        return ast.Or(_progress(f.right, v), ast.And(_progress(f.left, v), f))
    if isinstance(f, ast.Then):
        return ast.Or(ast.And(_progress(f.left, v), ast.Eventually(f.right)), f)
    raise AutomatonError(f"not a formula node: {f!r}")


def accepts_last(formula: ast.Formula, valuation: Valuation) -> bool:
    """Whether a trajectory whose last state has the truth values ``valuation`` satisfies
    ``formula`` at that state (the one-state trajectory ``v |= formula``; ``X`` strong).

    :raises AutomatonError: an atom of ``formula`` that ``valuation`` does not decide.
    """
    f = formula
    if isinstance(f, ast.TrueF):
        return True
    if isinstance(f, ast.FalseF | ast.Next | ast.Then):
        return False
    if isinstance(f, ast.Atom | ast.Compare):
        return _truth(f, valuation)
    if isinstance(f, ast.Not):
        return not accepts_last(f.operand, valuation)
    if isinstance(f, ast.And):
        return accepts_last(f.left, valuation) and accepts_last(f.right, valuation)
    if isinstance(f, ast.Or):
        return accepts_last(f.left, valuation) or accepts_last(f.right, valuation)
    if isinstance(f, ast.Implies):
        return not accepts_last(f.left, valuation) or accepts_last(f.right, valuation)
    if isinstance(f, ast.Eventually | ast.Always):
        return accepts_last(f.operand, valuation)
    if isinstance(f, ast.Until):
        return accepts_last(f.right, valuation)
    raise AutomatonError(f"not a formula node: {f!r}")


def progress_word(
    formula: ast.Formula, word: Sequence[Valuation]
) -> tuple[ast.Formula, bool | None]:
    """``formula`` progressed along every state of ``word``, and whether ``word`` itself
    satisfies ``formula`` (None for the empty word, which is never asked about)."""
    accepted: bool | None = None
    for valuation in word:
        budget.check_time()
        accepted = accepts_last(formula, valuation)
        formula = progress(formula, valuation)
    return formula, accepted


# -- simplification ----------------------------------------------------------------------------


def _key(f: ast.Formula) -> tuple[str, str]:
    return (str(f), repr(f))


def _operands(f: ast.Formula, cls: type[ast.And | ast.Or]) -> list[ast.Formula]:
    if isinstance(f, cls):
        return [*_operands(f.left, cls), *_operands(f.right, cls)]
    return [f]


def _junction(parts: Iterable[ast.Formula], cls: type[ast.And | ast.Or]) -> ast.Formula:
    """Flattened, constants absorbed, deduplicated, complementary pairs and absorbed operands
    removed (``x & (x | y) = x``), sorted by printed text, nested to the left."""
    unit, zero = (TRUE, FALSE) if cls is ast.And else (FALSE, TRUE)
    dual: type[ast.And | ast.Or] = ast.Or if cls is ast.And else ast.And
    seen: dict[ast.Formula, None] = {}
    for part in parts:
        for op in _operands(part, cls):
            if op == zero:
                return zero
            if op != unit:
                seen[op] = None
    if any(ast.Not(op) in seen for op in seen):
        return zero
    kept = [
        op
        for op in seen
        if not (isinstance(op, dual) and any(x in seen for x in _operands(op, dual)))
    ]
    if not kept:
        return unit
    ordered = sorted(kept, key=_key)
    out = ordered[0]
    for op in ordered[1:]:
        out = cls(out, op)
    return out


def _not(f: ast.Formula) -> ast.Formula:
    if isinstance(f, ast.TrueF):
        return FALSE
    if isinstance(f, ast.FalseF):
        return TRUE
    if isinstance(f, ast.Not):
        return f.operand
    return ast.Not(f)


def _implies(a: ast.Formula, b: ast.Formula) -> ast.Formula:
    if isinstance(a, ast.FalseF) or isinstance(b, ast.TrueF) or a == b:
        return TRUE
    if isinstance(a, ast.TrueF):
        return b
    if isinstance(b, ast.FalseF):
        return _not(a)
    return ast.Implies(a, b)


def _temporal(f: ast.Next | ast.Eventually | ast.Always, a: ast.Formula) -> ast.Formula:
    if isinstance(a, ast.FalseF):
        return FALSE  # X false (strong), F false, G false: no position satisfies false
    if isinstance(f, ast.Next):
        return ast.Next(a)
    if isinstance(a, ast.TrueF) or type(a) is type(f):
        return a  # F true, G true; F F a = F a, G G a = G a
    return type(f)(a)


def _until(a: ast.Formula, b: ast.Formula) -> ast.Formula:
    if isinstance(b, ast.TrueF | ast.FalseF) or isinstance(a, ast.FalseF) or a == b:
        return b
    if isinstance(a, ast.TrueF):
        return _temporal(ast.Eventually(b), b)
    return ast.Until(a, b)


def _then(a: ast.Formula, b: ast.Formula) -> ast.Formula:
    if isinstance(a, ast.FalseF) or isinstance(b, ast.FalseF):
        return FALSE
    return ast.Then(a, b)


def simplify(formula: ast.Formula) -> ast.Formula:
    """An equivalent formula (on every finite trajectory) with the rewrites of this module's
    docstring applied bottom up."""
    f = formula
    if isinstance(f, ast.Not):
        return _not(simplify(f.operand))
    if isinstance(f, ast.And | ast.Or):
        cls: type[ast.And | ast.Or] = ast.And if isinstance(f, ast.And) else ast.Or
        return _junction((simplify(op) for op in _operands(f, cls)), cls)
    if isinstance(f, ast.Implies):
        return _implies(simplify(f.left), simplify(f.right))
    if isinstance(f, ast.Next | ast.Eventually | ast.Always):
        return _temporal(f, simplify(f.operand))
    if isinstance(f, ast.Until):
        return _until(simplify(f.left), simplify(f.right))
    if isinstance(f, ast.Then):
        return _then(simplify(f.left), simplify(f.right))
    return f


# -- residual formulas of an FSPA's states ---------------------------------------------------


def valuation_of(atoms: Sequence[str], v: int) -> dict[str, bool]:
    """The valuation int ``v`` (bit ``i``: ``atoms[i]``) as truth values by atom text."""
    return {atom: bool((v >> i) & 1) for i, atom in enumerate(atoms)}


def residual_formulas(
    formula: ast.Formula, signature: StateSignature
) -> list[tuple[ast.Formula, bool]]:
    """For every state ``q`` of ``to_fspa(formula, signature)``, in state order: the formula
    progressed along a shortest word reaching ``q`` (breadth first over the FSPA's table,
    valuations in increasing order), and whether that word satisfies ``formula``.

    The initial state's residual is ``formula`` itself and its flag the FSPA's own (the
    empty trajectory is never asked about; a word leading back to the start decides it).
    """
    fspa = to_fspa(formula, signature)
    table = fspa.next_table
    out: dict[int, tuple[ast.Formula, bool]] = {0: (simplify(formula), fspa.is_accepting(0))}
    queue: deque[int] = deque([0])
    while queue:
        budget.check_time()
        p = queue.popleft()
        here = out[p][0]
        for v, q in enumerate(table[p].tolist()):
            if q not in out:
                valuation = valuation_of(fspa.atoms, v)
                out[q] = (progress(here, valuation), accepts_last(here, valuation))
                queue.append(q)
    if len(out) != fspa.n_states:
        raise AutomatonError(f"{fspa.n_states - len(out)} states unreachable from the start")
    return [out[q] for q in range(fspa.n_states)]


def residual_fingerprint_of_formula(
    formula: ast.Formula, accepting: bool, signature: StateSignature
) -> str:
    """The residual fingerprint of a state whose residual formula is ``formula`` and whose
    acceptance is ``accepting``: equal to ``residual_fingerprint(language_of(fspa), q)`` for
    the state ``q`` of any FSPA (over the same predicates) with that residual.

    ``formula``'s own FSPA reads the first state of the rest from its initial state, so its
    language (non-empty words; the start's flag is free in :func:`fingerprint`) is ``q``'s
    residual language; ``accepting`` stands for the empty rest.
    """
    return residual_hash(accepting, fingerprint(language_of(to_fspa(formula, signature))))


__all__ = [
    "Valuation",
    "accepts_last",
    "progress",
    "progress_word",
    "residual_fingerprint_of_formula",
    "residual_formulas",
    "simplify",
    "valuation_of",
]
