"""If-None-Match as RFC 9110 evaluates it: ``*``, weak comparison, lists."""

from __future__ import annotations

import pytest

from skillbank.api.conditional import none_match

ETAG = '"abc"'


@pytest.mark.parametrize(
    "header", ["*", " * ", '"abc"', 'W/"abc"', '"x", W/"abc"', '"x",W/"abc" ', 'W/"x", "abc"']
)
def test_matching_headers(header: str) -> None:
    assert none_match(header, ETAG)
    assert none_match(header, 'W/"abc"')


@pytest.mark.parametrize("header", [None, "", '"x"', 'W/"abcd"', "abc", '"ab", "c"', '"*"'])
def test_headers_that_do_not_match(header: str | None) -> None:
    assert not none_match(header, ETAG)
