"""Parsing and printing: precedence, aliases, chains, numbers, and positioned syntax errors."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from skillbank.bounds import MAX_NESTING_DEPTH
from skillbank.errors import SignatureError, SpecSyntaxError, UnknownPredicateError
from skillbank.spec import (
    Always,
    And,
    Atom,
    BinOp,
    Call,
    Compare,
    Eventually,
    FalseF,
    FieldRef,
    Implies,
    Index,
    Neg,
    Next,
    Not,
    Num,
    Or,
    StateSignature,
    Then,
    TrueF,
    Until,
    parse,
    parse_expr,
)

a, b, c, d = Atom("a"), Atom("b"), Atom("c"), Atom("d")
x, y = FieldRef("x"), FieldRef("y")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("a & b | c", Or(And(a, b), c)),
        ("a | b & c", Or(a, And(b, c))),
        ("a -> b | c", Implies(a, Or(b, c))),
        ("a -> b -> c", Implies(a, Implies(b, c))),
        ("a & b & c", And(And(a, b), c)),
        ("a | b | c", Or(Or(a, b), c)),
        ("a U b & c", And(Until(a, b), c)),
        ("a U b U c", Until(a, Until(b, c))),
        ("a T b U c", Then(a, Until(b, c))),
        ("!a U b", Until(Not(a), b)),
        ("F a & G b", And(Eventually(a), Always(b))),
        ("X !F G a", Next(Not(Eventually(Always(a))))),
        ("~a && b || c", Or(And(Not(a), b), c)),
        ("!(a & b)", Not(And(a, b))),
        ("true | false", Or(TrueF(), FalseF())),
        ("F(a & F(b & F c))", Eventually(And(a, Eventually(And(b, Eventually(c)))))),
        ("(a -> F b) U c", Until(Implies(a, Eventually(b)), c)),
        ("a\n  & # a comment\n  b", And(a, b)),
        ("Fx", Atom("Fx")),
        ("X(a)", Next(a)),
    ],
)
def test_formula_structure(text: str, expected: object) -> None:
    assert parse(text) == expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x < 3", Compare(x, "<", Num(3.0))),
        ("1 < x < 3", And(Compare(Num(1.0), "<", x), Compare(x, "<", Num(3.0)))),
        (
            "0 <= x < y <= 2",
            And(
                And(Compare(Num(0.0), "<=", x), Compare(x, "<", y)),
                Compare(y, "<=", Num(2.0)),
            ),
        ),
        ("F x >= 6", Eventually(Compare(x, ">=", Num(6.0)))),
        ("!x < 3", Not(Compare(x, "<", Num(3.0)))),
        ("-3 < x", Compare(Num(-3.0), "<", x)),
        ("-(3) < x", Compare(Neg(Num(3.0)), "<", x)),
        ("x > -2.5e-3", Compare(x, ">", Num(-0.0025))),
        ("x < 1E3", Compare(x, "<", Num(1000.0))),
        ("x < .5", Compare(x, "<", Num(0.5))),
        ("(x + 1) * 2 > y", Compare(BinOp("*", BinOp("+", x, Num(1.0)), Num(2.0)), ">", y)),
    ],
)
def test_comparisons(text: str, expected: object) -> None:
    assert parse(text) == expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x - y - 1", BinOp("-", BinOp("-", x, y), Num(1.0))),
        ("x - (y - 1)", BinOp("-", x, BinOp("-", y, Num(1.0)))),
        ("x + y * 2", BinOp("+", x, BinOp("*", y, Num(2.0)))),
        ("-x * y", BinOp("*", Neg(x), y)),
        ("x - -3", BinOp("-", x, Num(-3.0))),
        ("--x", Neg(Neg(x))),
        ("p[0]", Index(FieldRef("p"), 0)),
        ("p[-1]", Index(FieldRef("p"), -1)),
        ("-p[2]", Neg(Index(FieldRef("p"), 2))),
        ("norm(p_ee - p_r)", Call("norm", (BinOp("-", FieldRef("p_ee"), FieldRef("p_r")),))),
        ("max(x, y, 0)", Call("max", (x, y, Num(0.0)))),
        ("dot(p, p)[0]", Index(Call("dot", (FieldRef("p"), FieldRef("p"))), 0)),
    ],
)
def test_expressions(text: str, expected: object) -> None:
    assert parse_expr(text) == expected


@pytest.mark.parametrize(
    ("formula", "text"),
    [
        (Eventually(And(a, Eventually(And(b, Eventually(c))))), "F(a & F(b & F c))"),
        (Until(Implies(a, Eventually(b)), c), "(a -> F b) U c"),
        (And(Compare(Num(1.0), "<", x), Compare(x, "<", Num(3.0))), "1 < x < 3"),
        (Compare(Neg(Num(3.0)), "<", x), "-(3) < x"),
        (Compare(BinOp("-", x, Num(-3.0)), ">", Num(0.05)), "x - -3 > 0.05"),
        (Until(Until(a, b), c), "(a U b) U c"),
        (Implies(Implies(a, b), c), "(a -> b) -> c"),
        (And(a, And(b, c)), "a & (b & c)"),
        (Not(Next(a)), "!X a"),
    ],
)
def test_printer_uses_minimal_parentheses(formula: object, text: str) -> None:
    assert str(formula) == text
    assert parse(text) == formula


@pytest.mark.parametrize(
    ("text", "line", "column", "reason"),
    [
        ("", 1, 1, "empty"),
        ("a &", 1, 4, "end of input"),
        ("a & & b", 1, 5, "unexpected '&'"),
        ("F", 1, 2, "end of input"),
        ("(a | b", 1, 7, "end of input"),
        ("a | b)", 1, 6, "unexpected ')'"),
        ("a @ b", 1, 3, "unexpected character '@'"),
        ("x < F", 1, 5, "'F' is a keyword"),
        ("X < 3", 1, 1, "'X' is a keyword"),
        ("G\n\nU b", 3, 1, "'U' is a keyword"),
        ("x + 1", 1, 1, "found an arithmetic expression"),
        ("3", 1, 1, "found an arithmetic expression"),
        ("-a", 1, 1, "found an arithmetic expression"),
        ("nrm(x) < 3", 1, 1, "did you mean 'norm'"),
        ("p[1.5] < 2", 1, 3, "index must be an integer"),
        ("(a & b) < 3", 1, 2, "found a formula"),
        ("a U", 1, 4, "end of input"),
        ("a\n  & )", 2, 5, "unexpected ')'"),
        ("norm(x, y) < 1", 1, 1, "takes 1 argument"),
        ("min() < 1", 1, 1, "takes at least 1 argument"),
        ("x < 3 <", 1, 8, "end of input"),
        ("a b", 1, 3, "unexpected 'b'"),
        ("x <> 3", 1, 4, "unexpected '>'"),
        ("a -> ", 1, 5, "end of input"),
        ("p[0", 1, 4, "end of input"),
        ("x < true", 1, 5, "'true' is a keyword"),
        ("a && || b", 1, 6, "unexpected '||'"),
        ("x = 3", 1, 3, "unexpected character '='"),
        ("1e5e3 < x", 1, 4, "unexpected 'e3'"),
        ("x < 3 # done\n& (", 2, 4, "end of input"),
    ],
)
def test_malformed_specs_report_their_position(
    text: str, line: int, column: int, reason: str
) -> None:
    with pytest.raises(SpecSyntaxError) as info:
        parse(text)
    error = info.value
    assert (error.line, error.column) == (line, column)
    assert reason in error.reason
    # The snippet shows the offending line with a caret under the column.
    source_line = text.splitlines()[line - 1] if text else ""
    assert error.snippet == f"{source_line}\n{' ' * (column - 1)}^"


def test_keyword_error_says_it_is_a_keyword() -> None:
    with pytest.raises(SpecSyntaxError, match=r"keyword .*cannot be used as a name"):
        parse("F < 1")


SIGNATURE = StateSignature.build(3, {"x": 0, "p": (1, 3)}, {"psi_r": "x > 0", "psi_g": "x < 1"})


def test_parse_with_signature_checks_names() -> None:
    assert parse("F psi_r & x < 2", SIGNATURE) == And(
        Eventually(Atom("psi_r")), Compare(x, "<", Num(2.0))
    )
    with pytest.raises(UnknownPredicateError) as info:
        parse("F psi_q", SIGNATURE)
    assert "psi_r" in info.value.close_matches
    with pytest.raises(UnknownPredicateError, match="unknown field 'z'"):
        parse("z < 1", SIGNATURE)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("F x", "'x' is a field, not a predicate"),
        ("p < 1", "needs a scalar on each side"),
        ("p[2] < 1", "index 2 is out of range"),
        ("x[0] < 1", "is a scalar and cannot be indexed"),
    ],
)
def test_parse_with_signature_checks_shapes(text: str, message: str) -> None:
    with pytest.raises(SignatureError, match=message):
        parse(text, SIGNATURE)


def test_non_text_is_refused() -> None:
    with pytest.raises(SpecSyntaxError, match="expected text"):
        parse(42)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "text", ["!" * 500 + "a", "(" * 500 + "a" + ")" * 500, "x < -" * 450 + "1"]
)
def test_too_deep_nesting_is_a_syntax_error(text: str) -> None:
    with pytest.raises(SpecSyntaxError, match=f"nested more than {MAX_NESTING_DEPTH} levels"):
        parse(text)


def test_moderate_nesting_round_trips() -> None:
    formula = parse(" & ".join(f"F p{i}" for i in range(150)))
    assert parse(str(formula)) == formula


def _unary(levels: int) -> str:
    return "!" * levels + "a"


def _alternating(levels: int) -> str:
    """``a & (b | (a & ...))``: each level is a binary node and its parentheses (two deep)."""
    text = "c"
    for level in range(levels // 2):
        text = f"{'a &' if level % 2 else 'b |'} ({text})"
    return text


@pytest.mark.parametrize("build", [_unary, _alternating])
def test_nesting_is_bounded_by_the_shared_limit(build: Callable[[int], str]) -> None:
    formula = parse(build(MAX_NESTING_DEPTH))
    assert parse(str(formula)) == formula
    with pytest.raises(SpecSyntaxError, match=f"nested more than {MAX_NESTING_DEPTH} levels"):
        parse(build(MAX_NESTING_DEPTH + 2))


def test_thousands_of_parentheses_are_a_syntax_error() -> None:
    with pytest.raises(SpecSyntaxError, match="nested more than"):
        parse("(" * 1990 + "a" + ")" * 1990)
    with pytest.raises(SpecSyntaxError):
        parse("(" * 20000)
