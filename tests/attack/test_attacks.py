"""Attacks over real HTTP against a real ``skillbank serve``, on SQLite and on PostgreSQL.

Every attack checks the status, the error shape, that nothing was stored (rows counted in the
server's database) and that the server still answers its health check afterwards. Huge bodies
are sent piece by piece while the answer is awaited, as an attacker would: the answer must come
before the body is through, and the server's resident memory must not grow with the body.
"""

from __future__ import annotations

import http.client
import json
import socket
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from attack_server import MAX_UPLOAD, MiB, Target
from hostile import (
    counts,
    deep_header,
    deep_manifest,
    error_shape,
    lying_header,
    nan_weights,
    rezip,
    symlink_entry,
    traversal,
    zip_bomb,
    zip_bytes,
)
from serving import Answer, RssPeak, stream_request

from skillbank.bounds import MAX_DB_INT, MAX_NESTING_DEPTH

# real `skillbank serve` processes attacked over real HTTP: an end-to-end check (make test-e2e)
pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("attack")]

V1 = "/api/v1"
BOUNDARY = "attackboundary"
#: The opening of a multipart body whose bundle part then never ends.
BUNDLE_PART = (
    f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="bundle"; filename="b.zip"\r\n\r\n'
).encode()
UPLOAD = f"multipart/form-data; boundary={BOUNDARY}"
HUGE = 256 * MiB  # what the body claims, or would reach if it were read
RSS_SLACK_MIB = 48  # allowed growth of the server's memory during one attack


@pytest.fixture
def unchanged(target: Target) -> Iterator[None]:
    """Around a test: no row was stored, and the server still answers afterwards."""
    before = counts(target.db)
    yield
    assert counts(target.db) == before
    assert target.healthy()
    assert list(target.temp_dir.glob("*")) == []  # and no temporary file was left


def _upload(target: Target, data: bytes) -> httpx.Response:
    return httpx.post(
        f"{target.url}{V1}/skills",
        files={"bundle": ("b.zip", data)},
        headers=target.write,
        timeout=60,
    )


def _post_json(target: Target, path: str, body: str | bytes) -> httpx.Response:
    headers = {**target.write, "Content-Type": "application/json"}
    return httpx.post(f"{target.url}{V1}{path}", content=body, headers=headers, timeout=60)


# -- bodies: bounded, and refused before they are read ------------------------------------


@pytest.mark.parametrize("chunked", [False, True], ids=["content-length", "chunked"])
@pytest.mark.parametrize(
    ("path", "kind"),
    [
        ("/compositions", "application/json"),
        ("/skills", UPLOAD),
        ("/skills/reach_b/aliases/prod", "application/json"),
    ],
)
def test_a_huge_body_without_a_token_is_refused_unread(
    target: Target, unchanged: None, path: str, kind: str, chunked: bool
) -> None:
    method = "PUT" if "aliases" in path else "POST"
    with RssPeak(target.server) as rss:
        answer = stream_request(
            target.server.port,
            method,
            V1 + path,
            {"Content-Type": kind},
            HUGE,
            chunked=chunked,
            prefix=BUNDLE_PART if kind == UPLOAD else b"",
        )
    assert answer.status == 401, answer.body
    assert error_shape(answer)["code"] == "unauthorized"
    assert answer.headers["www-authenticate"] == "Bearer"
    assert answer.headers["connection"] == "close"
    assert answer.sent < HUGE // 4  # answered long before the body was through
    assert rss.growth_mib < RSS_SLACK_MIB


@pytest.mark.parametrize("chunked", [False, True], ids=["content-length", "chunked"])
@pytest.mark.parametrize(
    ("path", "kind", "limit"),
    [
        ("/compositions", "application/json", 1 * MiB),
        ("/skills", UPLOAD, MAX_UPLOAD),
    ],
)
def test_a_huge_body_with_a_token_is_413(
    target: Target, unchanged: None, path: str, kind: str, limit: int, chunked: bool
) -> None:
    headers = {**target.write, "Content-Type": kind}
    with RssPeak(target.server) as rss:
        answer = stream_request(
            target.server.port,
            "POST",
            V1 + path,
            headers,
            HUGE,
            chunked=chunked,
            prefix=BUNDLE_PART if kind == UPLOAD else b"",
        )
    assert answer.status == 413, answer.body
    error = error_shape(answer)
    assert error["code"] == "limit_exceeded"
    assert limit <= error["details"]["limit"] <= limit + MiB
    assert answer.headers["connection"] == "close"
    assert answer.sent < HUGE // 4
    assert rss.growth_mib < RSS_SLACK_MIB


def test_a_json_body_one_byte_over_the_limit_is_413_and_one_at_it_is_read(
    registered: Target, unchanged: None
) -> None:
    def body(size: int) -> bytes:
        text = json.dumps({"version": 0, "pad": ""})
        return text.replace('""', '"' + "x" * (size - len(text)) + '"').encode()

    assert len(body(MiB)) == MiB
    over = _post_json(registered, "/compositions", body(MiB + 1))
    assert over.status_code == 413 and error_shape(over)["code"] == "limit_exceeded"
    fits = _post_json(registered, "/compositions", body(MiB))  # read, then found wanting
    assert fits.status_code == 422 and error_shape(fits)["code"] == "validation_error"


# -- nesting and numbers ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "code"),
    [
        ({"formula": "(" * 1990 + "reach_b" + ")" * 1990}, "query_syntax_error"),
        (
            {"formula": "(" * (MAX_NESTING_DEPTH + 1) + "reach_b" + ")" * (MAX_NESTING_DEPTH + 1)},
            "query_syntax_error",
        ),
        (
            '{"formula": "reach_b", "options": ' + "[" * 100_000 + "]" * 100_000 + "}",
            "validation_error",
        ),
        ({"formula": "reach_b@99999999999999999999"}, "query_syntax_error"),
        ({"formula": f"reach_b@{MAX_DB_INT + 1}"}, "query_syntax_error"),
    ],
    ids=["parentheses", "parentheses-at-bound+1", "json", "selector-20-digits", "selector-int32+1"],
)
def test_deep_nesting_and_huge_numbers_are_422(
    registered: Target, unchanged: None, body: Any, code: str
) -> None:
    text = body if isinstance(body, str) else json.dumps(body)
    answer = _post_json(registered, "/compositions", text)
    assert answer.status_code == 422, answer.text
    error = error_shape(answer)
    assert error["code"] == code
    assert any(word in error["message"] for word in ("nested", "nests", "out of range"))


def test_a_version_number_beyond_an_integer_in_a_path_is_422(
    registered: Target, unchanged: None
) -> None:
    for route in ("", "/bundle", "/fspa"):
        answer = httpx.get(f"{registered.url}{V1}/skills/reach_b/versions/{'9' * 20}{route}")
        assert answer.status_code == 422 and error_shape(answer)["code"] == "validation_error"


# -- hostile bundles ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("attack", "needle"),
    [
        ("symlink", "is a symbolic link"),
        ("traversal", "escapes the bundle"),
        ("zip_bomb", "zip bomb"),
        ("lying_header", "header length 1000000000000 does not fit"),
        ("deep_header", "nests 5001 levels deep"),
        ("deep_manifest", "nests 5000 levels deep"),
        ("nan_weights", "non-finite"),
    ],
)
def test_a_hostile_bundle_is_422(
    target: Target, unchanged: None, bundle_factory: Any, tmp_path: Path, attack: str, needle: str
) -> None:
    good = zip_bytes(bundle_factory(name="hostile"), tmp_path)
    data = {
        "symlink": lambda: symlink_entry(good),
        "traversal": lambda: rezip(good, traversal),
        "zip_bomb": lambda: rezip(good, zip_bomb, method=zipfile.ZIP_DEFLATED),
        "lying_header": lambda: rezip(good, lying_header),
        "deep_header": lambda: rezip(good, deep_header),
        "deep_manifest": lambda: rezip(good, deep_manifest),
        "nan_weights": lambda: zip_bytes(nan_weights(bundle_factory(name="hostile")), tmp_path),
    }[attack]()
    answer = _upload(target, data)
    assert answer.status_code == 422, answer.text
    error = error_shape(answer)
    assert error["code"] == "artifact_error" and needle in error["message"], error
    assert httpx.get(f"{target.url}{V1}/skills/hostile").status_code == 404


# -- conditional downloads and HEAD -------------------------------------------------------


def test_if_none_match_star_is_304_and_head_answers_like_get(
    registered: Target, unchanged: None
) -> None:
    url = f"{registered.url}{V1}/skills/reach_b/versions/1/bundle"
    got = httpx.get(url)
    assert got.status_code == 200 and got.content
    for method in ("GET", "HEAD"):
        answer = httpx.request(method, url, headers={"If-None-Match": "*"})
        assert answer.status_code == 304 and answer.content == b""
        assert answer.headers["etag"] == got.headers["etag"]
    head = httpx.head(url)
    assert head.status_code == 200 and head.content == b""
    for name in ("etag", "content-length", "content-type", "accept-ranges"):
        assert head.headers[name] == got.headers[name], name


# -- request heads ------------------------------------------------------------------------


def test_an_oversized_request_head_is_431_in_the_error_shape(
    target: Target, unchanged: None
) -> None:
    whole = httpx.get(f"{target.url}{V1}/healthz", headers={"X-Pad": "a" * 100_000})
    assert whole.status_code == 431, whole.text
    assert error_shape(whole)["code"] == "request_header_fields_too_large"
    # a head trickling in beyond the limit is refused by the HTTP parser, in the same shape
    with socket.create_connection(("127.0.0.1", target.server.port), timeout=30) as sock:
        sock.sendall(b"GET /api/v1/healthz HTTP/1.1\r\nHost: x\r\n")
        raw = b""
        try:
            for i in range(64):
                sock.sendall(b"X-Pad-%d: " % i + b"a" * 1000 + b"\r\n")
                time.sleep(0.002)
        except (BrokenPipeError, ConnectionResetError):
            pass
        while chunk := sock.recv(65536):
            raw += chunk
    head, _, body = raw.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 431"), raw[:200]
    assert b"application/json" in head
    assert error_shape(Answer(431, {}, body))["code"] == "request_header_fields_too_large"


def _answer(sock: socket.socket) -> tuple[int, dict[str, str], bytes]:
    """Status, headers and body of the next response on ``sock`` (left open)."""
    response = http.client.HTTPResponse(sock)
    response.begin()
    return response.status, {k.lower(): v for k, v in response.getheaders()}, response.read()


def test_an_unparsable_request_is_400_in_the_error_shape(target: Target, unchanged: None) -> None:
    with socket.create_connection(("127.0.0.1", target.server.port), timeout=30) as sock:
        sock.sendall(b"GET /api/v1/healthz HTTP/1.1\r\nHost: x\r\nBad Header\x01: y\r\n\r\n")
        status, headers, body = _answer(sock)
        assert status == 400 and headers["content-type"] == "application/json"
        assert headers["connection"] == "close"
        assert error_shape(Answer(400, headers, body))["code"] == "bad_request"
        assert sock.recv(1) == b""  # and the connection is closed


def test_heads_within_the_limit_pass_in_pieces_and_one_after_another(
    target: Target, unchanged: None
) -> None:
    pads = [b"X-Pad-%d: " % i + b"a" * 1000 + b"\r\n" for i in range(12)]  # 12 KiB of 16
    with socket.create_connection(("127.0.0.1", target.server.port), timeout=30) as sock:
        sock.sendall(b"GET /api/v1/healthz HTTP/1.1\r\nHost: x\r\n")
        for pad in pads:
            sock.sendall(pad)
            time.sleep(0.002)
        sock.sendall(b"\r\n")
        assert _answer(sock)[0] == 200
        # on one connection, each head counts for itself: 40 of 4 KiB pass, in pieces
        for _ in range(40):
            for part in (b"GET /api/v1/healthz HTTP/1.1\r\nHost: x\r\n", *pads[:4], b"\r\n"):
                sock.sendall(part)
            assert _answer(sock)[0] == 200


def _answers(sock: socket.socket, n: int) -> list[tuple[int, dict[str, str], bytes]]:
    """The next ``n`` responses on ``sock``, read through one buffer (pipelined answers arrive
    together: a reader per response would lose what the one before it read ahead)."""
    stream = sock.makefile("rb")
    out = []
    for _ in range(n):
        status = int(stream.readline().split()[1])
        headers = {}
        while (line := stream.readline()) not in (b"\r\n", b""):
            name, _, value = line.decode("latin-1").partition(":")
            headers[name.strip().lower()] = value.strip()
        out.append((status, headers, stream.read(int(headers["content-length"]))))
    return out


def test_pipelined_requests_are_answered_in_order(registered: Target, unchanged: None) -> None:
    # HTTP/1.1 pipelining: 24 requests in one write, 1 KiB of head each (24 KiB together, over
    # the 16 KiB head limit: each head still counts for itself), answered one by one in order
    paths = [f"{V1}/skills/reach_b", f"{V1}/skills/no_such_skill", f"{V1}/healthz"] * 8
    pad = b"X-Pad: " + b"a" * 1000 + b"\r\n"
    batch = b"".join(b"GET %s HTTP/1.1\r\nHost: x\r\n%s\r\n" % (p.encode(), pad) for p in paths)
    with socket.create_connection(("127.0.0.1", registered.server.port), timeout=30) as sock:
        sock.sendall(batch)
        answers = _answers(sock, len(paths))
    assert [status for status, _, _ in answers] == [200, 404, 200] * 8
    for _, _, body in answers[::3]:
        assert json.loads(body)["name"] == "reach_b", body[:200]
    for status, headers, body in answers[1::3]:
        assert error_shape(Answer(status, headers, body))["code"] == "skill_not_found"
    for _, _, body in answers[2::3]:
        assert json.loads(body)["status"] == "ok"
