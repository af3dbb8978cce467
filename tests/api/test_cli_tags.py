"""``skillbank skill tag`` and ``skillbank skill list``'s filters against a real server."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from skillbank.cli import main
from skillbank.skills.bundle import save_bundle

GRID = "skillbank/GridWorld-v0"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_tag_then_list_by_tag_world_and_text(
    live_server: str,
    secrets: dict[str, str],
    bundle_factory: Any,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    conn = ["--url", live_server, "--token", secrets["write"]]
    for name, spec in (("reach_b", "F b"), ("reach_r", "F r")):
        save_bundle(bundle_factory(name=name, spec=spec), tmp_path / f"{name}.zip")
        assert _run(capsys, "skill", "register", str(tmp_path / f"{name}.zip"), *conn)[0] == 0

    status, out, err = _run(capsys, "skill", "tag", "reach_b", "team=arm", "stage=beta", *conn)
    assert status == 0, err
    assert [line.split() for line in out.splitlines()] == [
        ["KEY", "VALUE"],
        ["stage", "beta"],
        ["team", "arm"],
    ]
    status, out, _ = _run(capsys, "skill", "tag", "reach_b", "--remove", "stage", "--json", *conn)
    assert status == 0 and json.loads(out)["tags"] == {"team": "arm"}
    status, out, _ = _run(
        capsys, "skill", "tag", "reach_r", "team=arm", "--version", "1", "--json", *conn
    )
    assert status == 0 and json.loads(out) == {
        "name": "reach_r",
        "version": "1",
        "tags": {"team": "arm"},
    }

    status, out, _ = _run(capsys, "skill", "list", "--tag", "team=arm", "--world", GRID, *conn)
    assert status == 0
    lines = out.splitlines()
    assert lines[0].split() == ["NAME", "LATEST", "SPEC", "WORLD_IDS", "ALIASES", "TAGS"]
    assert [line.split()[0] for line in lines[1:]] == ["reach_b", "reach_r"]
    assert "team=arm" in lines[1]
    status, out, _ = _run(
        capsys, "skill", "list", "--tag", "team=arm", "--q", "F R", "--json", *conn
    )
    page = json.loads(out)
    assert status == 0 and (page["count"], [s["name"] for s in page["data"]]) == (1, ["reach_r"])
    status, out, _ = _run(
        capsys, "skill", "list", "--creator", "write-token", "--created-after", "2000-01-01",
        "--json", *conn,
    )  # fmt: skip
    assert status == 0 and json.loads(out)["count"] == 2

    # refusals: one line each, exit 1
    status, _, err = _run(capsys, "skill", "tag", "reach_b", "team", *conn)
    assert status == 1 and err == "error: invalid tag 'team': write it KEY=VALUE\n"
    status, _, err = _run(capsys, "skill", "tag", "reach_b", "team=two words", *conn)
    assert status == 1 and err.startswith("error: invalid tag value 'two words'")
    status, _, err = _run(capsys, "skill", "tag", "reach_b", *conn)
    assert status == 1 and "give a KEY=VALUE tag" in err
    status, _, err = _run(capsys, "skill", "tag", "reach_b", "--remove", "nope", *conn)
    assert status == 1 and "has no tag 'nope'" in err
    status, _, err = _run(capsys, "skill", "list", "--tag", "x", *conn)
    assert status == 1 and "write it KEY=VALUE" in err
