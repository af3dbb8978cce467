"""``skillbank compose --wait``, ``policy download`` and ``worker --once`` against a live server."""

from __future__ import annotations

import json
import re
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import uvicorn

import skillbank.cli as cli
from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.runtime import load_policy
from skillbank.skills.bundle import SkillBundle, save_bundle


@pytest.fixture(autouse=True)
def compose_commands(monkeypatch: pytest.MonkeyPatch) -> None:
    if "skillbank.cli_compose" not in cli.COMMAND_MODULES:
        monkeypatch.setattr(cli, "COMMAND_MODULES", [*cli.COMMAND_MODULES, "skillbank.cli_compose"])


def _serve(app: Any) -> Iterator[str]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "uvicorn did not start"
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{sock.getsockname()[1]}"
    finally:
        server.should_exit = True
        thread.join(timeout=20)
        sock.close()


def _server(tmp_path: Path, bundles: dict[str, SkillBundle], workers: int) -> tuple[Any, str, str]:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    app = create_app(Settings(database_url=url, workers=workers, chunk_size=64 * 1024))
    for name in ("phi1", "phi2"):
        save_bundle(bundles[name], tmp_path / f"{name}.zip")
        app.state.registry.register_bundle(tmp_path / f"{name}.zip")
    secret = tokens.create_token(app.state.registry.db, ["write"], "cli")[0]
    return app, url, secret


def test_compose_wait_then_download(
    tmp_path: Path, grid_bundles: dict[str, SkillBundle], capsys: pytest.CaptureFixture[str]
) -> None:
    app, _, secret = _server(tmp_path, grid_bundles, workers=1)
    for base in _serve(app):
        client = ["--url", base, "--token", secret, "--json"]
        status = cli.main(["compose", "phi1 & phi2", "--method", "max", "--wait", *client])
        out = capsys.readouterr().out
        assert status == 0, out
        composition = json.loads(out)
        assert composition["status"] == "succeeded"
        assert composition["formula"] == "phi1@1 & phi2@1"
        target = tmp_path / "policy.zip"
        assert cli.main(["policy", "download", composition["id"], "-o", str(target), *client]) == 0
        assert json.loads(capsys.readouterr().out)["path"] == str(target)
        assert load_policy(target).manifest["formula"] == "phi1@1 & phi2@1"
        # --quiet prints the id alone, for scripts
        quiet = ["--url", base, "--token", secret]
        assert cli.main(["compose", "phi1 & phi2", "--method", "max", "--wait", "-q", *quiet]) == 0
        assert capsys.readouterr().out == f"{composition['id']}\n"
        # refusals are one line on stderr and a non-zero exit
        assert cli.main(["compose", "phi1 & nope", *client]) == 1
        assert "no skill named 'nope'" in capsys.readouterr().err
    app.state.registry.db.dispose()


def test_worker_once_runs_what_a_server_without_workers_queued(
    tmp_path: Path, grid_bundles: dict[str, SkillBundle], capsys: pytest.CaptureFixture[str]
) -> None:
    app, url, secret = _server(tmp_path, grid_bundles, workers=0)
    for base in _serve(app):
        client = ["--url", base, "--token", secret, "--json"]
        assert cli.main(["compose", "phi1 | phi2", *client]) == 0
        queued = json.loads(capsys.readouterr().out)
        assert queued["status"] == "queued"
        assert cli.main(["worker", "--once", "--database-url", url, "--json"]) == 0
        # the composition, and the registrations' two jobs of the skills' own exact figures
        assert json.loads(capsys.readouterr().out) == {"jobs_run": 3, "jobs_recovered": 0}
        target = tmp_path / "or.zip"
        assert cli.main(["policy", "download", queued["id"], "-o", str(target), *client]) == 0
        assert load_policy(target).manifest["formula"] == "phi1@1 | phi2@1"
    app.state.registry.db.dispose()


def test_compose_validate_wait_prints_the_validation(
    tmp_path: Path, grid_bundles: dict[str, SkillBundle], capsys: pytest.CaptureFixture[str]
) -> None:
    app, _, secret = _server(tmp_path, grid_bundles, workers=1)
    for base in _serve(app):
        client = ["--url", base, "--token", secret]
        status = cli.main(["compose", "phi1 & phi2", "--validate", "--wait", *client])
        out, err = capsys.readouterr()
        assert status == 0, err
        line = next(x for x in out.splitlines() if x.startswith("validation "))
        # "validation ID: success 200/200 = 1.000, 95% wilson [0.981, 1.000]"
        assert re.fullmatch(
            r"validation [0-9a-f-]{36}: success (\d+)/200 = [01]\.\d{3}, "
            r"95% wilson \[[01]\.\d{3}, [01]\.\d{3}\]",
            line,
        ), line
        assert "validation: succeeded" in err  # its job was followed
        # --json: the composition as the API shows it, with the finished validation
        status = cli.main(["compose", "phi1 & phi2", "--validate", "--wait", *client, "--json"])
        composition = json.loads(capsys.readouterr().out)
        assert status == 0
        assert [v["status"] for v in composition["validations"]] == ["succeeded", "succeeded"]
        assert all(v["report"]["episodes"] == 200 for v in composition["validations"])
    app.state.registry.db.dispose()


def test_compositions_list_show_and_ids_that_are_not_compositions(
    tmp_path: Path, grid_bundles: dict[str, SkillBundle], capsys: pytest.CaptureFixture[str]
) -> None:
    app, _, secret = _server(tmp_path, grid_bundles, workers=1)
    for base in _serve(app):
        client = ["--url", base, "--token", secret]
        ids = []
        for formula in ("phi1 & phi2", "phi1 | phi2", "phi2"):
            assert cli.main(["compose", formula, "--wait", *client, "--json"]) == 0
            ids.append(json.loads(capsys.readouterr().out)["id"])
        # paged like the API, newest first
        assert cli.main(["compositions", "list", "--limit", "2", *client, "--json"]) == 0
        page = json.loads(capsys.readouterr().out)
        assert page["count"] == 3 and [c["id"] for c in page["data"]] == ids[::-1][:2]
        assert cli.main(["compositions", "list", "--offset", "2", "--limit", "2", *client]) == 0
        out, err = capsys.readouterr()
        assert out.splitlines()[0].split()[:3] == ["ID", "STATUS", "FORMULA"]
        assert ids[0] in out and ids[2] not in out
        assert "compositions 3-3 of 3" in err
        assert cli.main(["compositions", "list", "--limit", "1", *client]) == 0
        assert "compositions 1-1 of 3; --offset 1 for more" in capsys.readouterr().err

        assert cli.main(["compositions", "show", ids[0], *client]) == 0
        out = capsys.readouterr().out
        assert ids[0] in out and "operands: phi1@1, phi2@1" in out
        assert cli.main(["compositions", "show", ids[0], *client, "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["formula"] == "phi1@1 & phi2@1"

        # a job id where a composition id is expected says whose job it is
        job_id = _job_of(app, ids[1])
        for argv in (
            ["compositions", "show", job_id],
            ["policy", "download", job_id, "-o", str(tmp_path)],
        ):
            assert cli.main([*argv, *client]) == 1
            err = capsys.readouterr().err
            assert err == (
                f"error: {job_id} is the id of a composition job, not of a composition; its "
                f"composition is {ids[1]} (`skillbank compositions show {ids[1]}`)\n"
            )
        assert cli.main(["validate", job_id, *client]) == 2
        assert f"its composition is {ids[1]}" in capsys.readouterr().err
        # a validation's job and the validation itself name the composition validated
        assert cli.main(["compose", "phi2", "--validate", "--wait", *client, "--json"]) == 0
        validation = json.loads(capsys.readouterr().out)["validations"][0]
        for ident, what in (
            (validation["job"]["id"], "is the id of a validation job"),
            (validation["id"], "is a validation id"),
        ):
            assert cli.main(["compositions", "show", ident, *client]) == 1
            err = capsys.readouterr().err
            assert f"{ident} {what}" in err and f"it validates composition {ids[2]}" in err
        # an unknown UUID, and text that is no UUID at all
        unknown = "00000000-0000-4000-8000-000000000000"
        assert cli.main(["compositions", "show", unknown, *client]) == 1
        assert capsys.readouterr().err == f"error: no composition '{unknown}'\n"
        assert cli.main(["compositions", "show", "phi2", *client]) == 1
        err = capsys.readouterr().err
        assert "'phi2' is not a composition id (a UUID" in err and "pattern" not in err
    app.state.registry.db.dispose()


def _job_of(app: Any, composition_id: str) -> str:
    from skillbank.registry.compositions import CompositionStore

    job = CompositionStore(app.state.registry).get(composition_id).job
    assert job is not None
    return str(job.id)


def test_compose_help_lists_every_option_key(capsys: pytest.CaptureFixture[str]) -> None:
    from dataclasses import fields

    from skillbank.compose.service import CompositionOptions

    with pytest.raises(SystemExit) as done:
        cli.main(["compose", "--help"])
    assert done.value.code == 0
    help_text = " ".join(capsys.readouterr().out.split())
    keys = [f"{field.name} ({field.default})" for field in fields(CompositionOptions)]
    assert "accept_mismatched_rewards (False)" in keys
    for key in keys:
        assert key in help_text


def test_bad_option_says_where_the_keys_are(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["compose", "a & b", "--option", "alpha", "--url", "http://127.0.0.1:9"]) == 1
    assert "`skillbank compose --help` lists the keys" in capsys.readouterr().err


def test_compositions_show_says_what_moved_and_recompose_composes_it_again(
    tmp_path: Path, grid_bundles: dict[str, SkillBundle], capsys: pytest.CaptureFixture[str]
) -> None:
    import dataclasses

    app, _, secret = _server(tmp_path, grid_bundles, workers=1)
    for base in _serve(app):
        client = ["--url", base, "--token", secret]
        assert cli.main(["compose", "phi1 & phi2", "--wait", *client, "--json"]) == 0
        old = json.loads(capsys.readouterr().out)["id"]
        assert cli.main(["compositions", "show", old, *client]) == 0
        out = capsys.readouterr().out
        assert "written: phi1 & phi2" in out and "  phi2: composed phi2@1, now phi2@1\n" in out
        assert "stale: up to date" in out
        # nothing moved: refused, one line, and nothing queued
        assert cli.main(["compositions", "recompose", old, *client]) == 1
        assert "is not stale, recomposing would change nothing" in capsys.readouterr().err

        phi2 = grid_bundles["phi2"]
        newer = phi2.manifest.model_copy(update={"version_label": "newer"})
        save_bundle(dataclasses.replace(phi2, manifest=newer), tmp_path / "phi2-v2.zip")
        app.state.registry.register_bundle(tmp_path / "phi2-v2.zip")
        assert cli.main(["compositions", "show", old, *client]) == 0
        out = capsys.readouterr().out
        assert "  phi2: composed phi2@1, now phi2@2 (moved)\n" in out
        assert "stale: STALE (phi2 resolves to phi2@2 now (was phi2@1))" in out
        assert f"`skillbank compositions recompose {old}`" in out
        assert cli.main(["compositions", "list", *client]) == 0
        header, row = capsys.readouterr().out.splitlines()
        assert header.split()[-1] == "STALE" and row.startswith(old) and row.endswith("yes")

        assert cli.main(["compositions", "recompose", old, "--wait", "-q", *client]) == 0
        out, err = capsys.readouterr()
        new = out.strip()
        assert re.fullmatch(r"[0-9a-f-]{36}", new) and new != old
        assert "recomposed as" not in err  # --quiet: the id alone
        assert "composition: succeeded" in err  # its job was followed
        assert cli.main(["compositions", "show", new, *client, "--json"]) == 0
        shown = json.loads(capsys.readouterr().out)
        assert (shown["status"], shown["recomposed_from"], shown["stale"]) == (
            "succeeded",
            old,
            False,
        )
        assert cli.main(["compositions", "show", old, *client]) == 0
        assert f"recomposed as: {new}" in capsys.readouterr().out
        # again: the same recomposition, said so
        assert cli.main(["compositions", "recompose", old, *client]) == 0
        assert f"already composed as {new}" in capsys.readouterr().err
    app.state.registry.db.dispose()
