"""``skillbank train --remote`` and ``skillbank trainings list|show|cancel`` against a server."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import uvicorn

from skillbank.api import create_app
from skillbank.cli import main
from skillbank.config import Settings
from skillbank.registry import tokens

QUICK = '{"n_envs": 256, "eval_episodes": 10}'


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def conn(tmp_path: Path) -> Iterator[list[str]]:
    """``--url`` and ``--token`` of a server (SQLite) whose app runs one job worker."""
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'cli.db'}", workers=1, chunk_size=64 * 1024
    )
    app = create_app(settings)
    secret = tokens.create_token(app.state.registry.db, ["write"], "cli")[0]
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 120  # a loaded machine starts the app slowly
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "uvicorn did not start"
        time.sleep(0.02)
    try:
        yield ["--url", f"http://127.0.0.1:{sock.getsockname()[1]}", "--token", secret]
    finally:
        server.should_exit = True
        thread.join(timeout=20)
        sock.close()
        app.state.registry.db.dispose()


def test_a_remote_training_is_followed_to_its_version_listed_shown_and_not_cancelled(
    conn: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    train = ["train", "grid", "F b", "--name", "reach_b", "--remote", "--config", QUICK]
    status, out, err = _run(
        capsys, *train, "--steps", "4096", "--seed", "2", "--alias", "candidate", *conn
    )
    assert status == 0, err
    assert out.startswith("registered reach_b@1 (training ") and "evaluated success" in out
    assert "; validation " in out and "queued" in out
    assert "reach_b seed 2" in err and "4096" in err  # the progress bar, on stderr
    training_id = out.split("(training ", 1)[1].split(")", 1)[0]

    status, out, _ = _run(capsys, "trainings", "list", *conn)
    assert status == 0 and out.splitlines()[0].split()[:3] == ["ID", "STATUS", "NAME"]
    assert training_id in out and "reach_b@1" in out
    status, out, _ = _run(capsys, "trainings", "show", training_id, *conn, "--json")
    shown = json.loads(out)
    assert status == 0 and shown["status"] == "succeeded" and shown["seeds"] == [2]
    assert shown["alias"] == "candidate" and shown["runs"][0]["curve"]
    status, out, _ = _run(capsys, "trainings", "show", training_id, *conn)
    assert status == 0 and "spec: F b" in out and "registered reach_b@1" in out
    assert "RESUMED" in out and "CHECKPOINTS" in out  # each seed's attempt: resumed, saved
    status, _, err = _run(capsys, "trainings", "cancel", training_id, *conn)
    assert status == 1 and "has succeeded (registered reach_b@1)" in err
    status, _, err = _run(capsys, "trainings", "show", "reach_b", *conn)
    assert status == 1 and "is not a training id" in err


def test_a_remote_training_of_several_seeds_shows_each_and_registers_the_best(
    conn: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    config = '{"n_envs": 64, "eval_episodes": 10}'
    train = ["train", "grid", "F r & F g", "--name", "reach_rg", "--remote", "--config", config]
    status, out, err = _run(capsys, *train, "--steps", "6000", "--seeds", "3,5", *conn)
    assert status == 0, err
    assert "reach_rg seed 3" in err and "reach_rg seed 5" in err  # a bar per seed
    assert out.startswith("registered reach_rg@1 (training ") and "the best of 2)" in out
    registered = out
    training_id = out.split("(training ", 1)[1].split(",", 1)[0]
    status, out, _ = _run(capsys, "trainings", "show", training_id, *conn, "--json")
    shown = json.loads(out)
    best = [r["seed"] for r in shown["runs"] if r["result"].get("selected")]
    assert shown["seeds"] == [3, 5] and len(best) == 1
    assert f"seed {best[0]} the best of 2" in registered
    status, out, _ = _run(capsys, "trainings", "show", training_id, *conn)
    lines = out.splitlines()
    runs = [line.split() for line in lines if line.split()[:1] in (["3"], ["5"])]
    assert [r[0] for r in runs] == ["3", "5"] and all(r[1] == "succeeded" for r in runs)
    assert sum("(registered)" in line for line in lines) == 1
    status, out, _ = _run(capsys, "trainings", "list", *conn)
    header = out.splitlines()[0].split()
    assert "SEEDS" in header
    row = next(line for line in out.splitlines() if training_id in line)
    assert f"{best[0]}*" in row and "(2/2)" in row
    with pytest.raises(SystemExit) as exited:
        main([*train, "--seeds", "1,x", *conn])
    assert exited.value.code == 2 and "not a list of seeds" in capsys.readouterr().err


def test_a_remote_training_queued_without_waiting_is_cancelled(
    conn: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    long = ["--steps", "1000000", "--config", '{"n_envs": 16, "eval_episodes": 10}']
    train = ["train", "grid", "F b", "--name", "slow", "--remote", "--no-wait", *long]
    status, out, err = _run(capsys, *train, *conn, "--json")
    assert status == 0, err
    queued = json.loads(out)
    assert queued["status"] in ("queued", "running") and queued["budget"] == 1_000_000
    status, out, err = _run(capsys, "trainings", "cancel", queued["id"], *conn, "--json")
    assert status == 0, err
    assert json.loads(out)["status"] == "cancelled"
    status, out, _ = _run(capsys, "trainings", "list", *conn)
    assert "cancelled" in out.splitlines()[1]
    bad = ["train", "grid", "F b", "--name", "x", "--remote", "--steps", "0", *conn]
    status, _, err = _run(capsys, *bad)
    assert status == 1 and "must lie in 1..1000000, got 0" in err and err.count("\n") == 1


def test_a_composition_is_fine_tuned_from_the_command_line(
    conn: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    for name, spec in (("phi1", "F r & F g"), ("phi2", "F b")):
        skill = train_skill("grid", spec, ValueIterationConfig(tol=1e-6, eval_episodes=4))
        save_bundle(to_bundle(skill, name), tmp_path / f"{name}.zip")
        assert _run(capsys, "skill", "register", str(tmp_path / f"{name}.zip"), *conn)[0] == 0
    status, out, err = _run(capsys, "compose", "phi1 & phi2", "--wait", "-q", *conn)
    assert status == 0, err
    composition = out.strip()
    finetune = ["compositions", "finetune", composition, "--name", "both", "--steps", "20000"]
    status, out, err = _run(capsys, *finetune, "--config", QUICK, "--no-validate", *conn)
    assert status == 0, err
    assert out.startswith("registered both@1 (training ") and "validation" not in out
    training_id = out.split("(training ", 1)[1].split(")", 1)[0]
    status, out, _ = _run(capsys, "trainings", "show", training_id, *conn)
    assert f"from composition: {composition}" in out and "spec: (F r & F g) & (F b)" in out
    status, _, err = _run(capsys, "compositions", "finetune", "nope", "--name", "x", *conn)
    assert status == 1 and "'nope' is not a composition id" in err
