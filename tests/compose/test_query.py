import pytest

from skillbank.compose.query import QueryAnd, QueryOr, SkillRef, parse_query
from skillbank.errors import QuerySyntaxError


def test_conjunction_of_two_refs() -> None:
    query = parse_query("traverse & interrupt")
    assert query.tree == QueryAnd((SkillRef("traverse"), SkillRef("interrupt")))
    assert query.acceptance_text() == "0 & 1"
    assert query.is_conjunction


def test_selectors_and_nesting() -> None:
    query = parse_query("(a | b@3) & c@production")
    assert query.refs == (SkillRef("a"), SkillRef("b", "3"), SkillRef("c", "production"))
    assert query.acceptance_text() == "(0 | 1) & 2"
    assert not query.is_conjunction
    assert str(query) == "(a | b@3) & c@production"


def test_same_skill_twice_is_one_component() -> None:
    query = parse_query("a | (a & b)")
    assert query.refs == (SkillRef("a"), SkillRef("b"))
    assert query.acceptance_text() == "0 | (0 & 1)"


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
