import pytest

from skillbank.bounds import MAX_DB_INT, MAX_NESTING_DEPTH
from skillbank.compose.query import QueryAnd, QueryOr, SkillRef, parse_query
from skillbank.errors import QuerySyntaxError


def test_conjunction_of_two_refs() -> None:
    query = parse_query("traverse & interrupt")
    assert query.tree == QueryAnd((SkillRef("traverse"), SkillRef("interrupt")))
    assert str(query.acceptance()) == "0 & 1"
    assert query.is_conjunction


def test_selectors_and_nesting() -> None:
    query = parse_query("(a | b@3) & c@production")
    assert query.refs == (SkillRef("a"), SkillRef("b", "3"), SkillRef("c", "production"))
    assert str(query.acceptance()) == "(0 | 1) & 2"
    assert not query.is_conjunction
    assert str(query) == "(a | b@3) & c@production"


def test_same_skill_twice_is_one_component() -> None:
    query = parse_query("a | (a & b)")
    assert query.refs == (SkillRef("a"), SkillRef("b"))
    assert str(query.acceptance()) == "0 | (0 & 1)"


def test_associative_chains_flatten() -> None:
    query = parse_query("a & b & (c & d)")
    assert isinstance(query.tree, QueryAnd)
    assert len(query.tree.operands) == 4
    assert isinstance(parse_query("a | b | c").tree, QueryOr)


def test_round_trip_through_text() -> None:
    for text in ["a", "a & b", "(a | b) & c", "a | (b & c@2)", "x.y-z@v1.2"]:
        assert str(parse_query(str(parse_query(text)))) == str(parse_query(text))


@pytest.mark.parametrize(
    ("text", "column"),
    [
        ("a &", 4),
        ("& a", 1),
        ("a b", 3),
        ("(a", 3),
        ("a @", 4),
        ("a $ b", 3),
        ("a & (b | )", 10),
        ("a && b", 4),
        ("", 1),
    ],
)
def test_syntax_errors_carry_the_column(text: str, column: int) -> None:
    with pytest.raises(QuerySyntaxError) as info:
        parse_query(text)
    assert info.value.column == column
    assert "^" in str(info.value)


def _alternating(levels: int) -> str:
    """``a & (b | (a & (b | ...)))`` with ``levels`` nested parentheses."""
    text = "c"
    for level in range(levels):
        text = f"{'a &' if level % 2 else 'b |'} ({text})"
    return text


@pytest.mark.parametrize(
    "text",
    [
        "(" * (MAX_NESTING_DEPTH + 1) + "a" + ")" * (MAX_NESTING_DEPTH + 1),
        "(" * 1990 + "a" + ")" * 1990,
        _alternating(MAX_NESTING_DEPTH + 1),
        _alternating(400),
        "(" * 5000,
    ],
)
def test_nesting_beyond_the_bound_is_a_syntax_error(text: str) -> None:
    with pytest.raises(QuerySyntaxError, match="nested more than") as info:
        parse_query(text)
    opening = [column for column, char in enumerate(text, 1) if char == "("]
    assert info.value.column == opening[MAX_NESTING_DEPTH]  # every "(" precedes every ")"
    assert info.value.code == "query_syntax_error"


def test_nesting_at_the_bound_parses_and_prints() -> None:
    query = parse_query(_alternating(MAX_NESTING_DEPTH))
    assert query.refs == (SkillRef("a"), SkillRef("b"), SkillRef("c"))
    assert parse_query(str(query)).tree == query.tree
    deep = parse_query("(" * MAX_NESTING_DEPTH + "a@2" + ")" * MAX_NESTING_DEPTH)
    assert deep.tree == SkillRef("a", "2")


@pytest.mark.parametrize(
    ("text", "column"),
    [
        ("a@9999999999", 3),
        ("a & b@" + "9" * 30, 7),
        ("a@" + "1" * 5000, 3),
        (f"(a | b@{MAX_DB_INT + 1})", 8),
    ],
)
def test_version_numbers_beyond_a_database_integer_are_refused(text: str, column: int) -> None:
    with pytest.raises(QuerySyntaxError, match="out of range") as info:
        parse_query(text)
    assert info.value.column == column


def test_version_numbers_within_a_database_integer_parse() -> None:
    assert parse_query(f"a@{MAX_DB_INT}").refs == (SkillRef("a", str(MAX_DB_INT)),)
    assert parse_query("a@0002147483647").refs == (SkillRef("a", "0002147483647"),)
    assert parse_query("a@99999999999x").refs == (SkillRef("a", "99999999999x"),)
