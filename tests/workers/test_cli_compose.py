"""``skillbank compose --wait``, ``policy download`` and ``worker --once`` against a live server."""

from __future__ import annotations

import json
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
        assert json.loads(capsys.readouterr().out) == {"jobs_run": 1, "jobs_recovered": 0}
        target = tmp_path / "or.zip"
        assert cli.main(["policy", "download", queued["id"], "-o", str(target), *client]) == 0
        assert load_policy(target).manifest["formula"] == "phi1@1 | phi2@1"
    app.state.registry.db.dispose()
