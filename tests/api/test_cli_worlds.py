"""``skillbank world list | show``, the CLI's world-file rule (a ``*.toml`` path is a world
file for local commands, refused by those that talk to a server) and ``zoo register``
skipping the skills whose worlds the server lacks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI

from skillbank.cli import main
from skillbank.worlds import get_world

# the grid world's env under another id, with predicates of its own
GRID_FILE = """\
id = "{id}"
entry_point = "skillbank.sim.gridworld:GridWorldEnv"
description = "the grid world's env, from a file"
episode_steps = 60
episode_steps_kwarg = "horizon"

[observation]
size = 2

[fields]
x = 0
y = 1

{constants}
[predicates]
p = "(5 < x) & (7 < y)"
low = {{ expr = "y < {low}", actionable = false }}

[model]
source = "exact_model"
"""
NOWHERE = "http://127.0.0.1:9"  # nothing listens: a command that got this far would say so


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def _world_file(tmp_path: Path, world_id: str, constants: bool = False) -> Path:
    path = tmp_path / "grid_copy.toml"
    if constants:
        text = GRID_FILE.format(
            id=world_id, constants="[constants]\ncorner = [6.0, 8.0]\n", low="corner[0] - 4"
        )
    else:
        text = GRID_FILE.format(id=world_id, constants="", low="2")
    path.write_text(text)
    return path


def test_world_list_shows_every_world_this_installation_knows(
    capsys: pytest.CaptureFixture[str],
) -> None:
    status, out, _ = _run(capsys, "world", "list")
    assert status == 0
    lines = out.splitlines()
    assert lines[0].split() == ["ID", "ALIASES", "SOURCE", "FINGERPRINT", "DESCRIPTION"]
    grid = get_world("grid")
    row = next(line for line in lines if line.startswith(grid.id))
    assert row.split()[:4] == [grid.id, "grid", "built-in", grid.fingerprint[:12]]
    status, out, _ = _run(capsys, "world", "list", "--json")
    listed = {w["id"]: w for w in json.loads(out)}
    assert {"skillbank/GridWorld-v0", "skillbank/Plates-v0", "skillbank/PlatesEE-v0"} <= set(listed)
    for world_id, entry in listed.items():
        assert entry["world_fingerprint"] == get_world(world_id).fingerprint
    assert listed["skillbank/PlatesEE-v0"]["aliases"] == ["plates_ee"]


def test_world_show_gives_fields_predicates_spaces_capabilities_and_identity(
    capsys: pytest.CaptureFixture[str],
) -> None:
    status, out, _ = _run(capsys, "world", "show", "grid")
    assert status == 0
    grid = get_world("grid")
    assert out.startswith(f"id                 {grid.id}\n")
    assert f"world fingerprint  {grid.fingerprint}" in out
    assert "gymnasium " in out and "exact_model=yes" in out and "goal_relabelling=no" in out
    assert "actions            Discrete(5)" in out
    predicates = [" ".join(line.split()) for line in out[out.index("PREDICATE") :].splitlines()]
    assert predicates[1:] == [
        "b yes 1 < x < 3 & 6 < y < 8",
        "g yes 4 < x < 6 & 4 < y < 6",
        "r yes 1 < x < 3 & 1 < y < 3",
    ]
    status, out, _ = _run(capsys, "world", "show", "skillbank/GridWorld-v0", "--json")
    data = json.loads(out)
    assert status == 0
    assert {k: v for k, v in data.items() if k != "spaces"} == json.loads(
        json.dumps(grid.describe())
    )
    assert data["spaces"]["action_space"] == {"type": "discrete", "n": 5}
    assert data["spaces"]["observation_space"]["shape"] == [2]


def test_world_show_reads_a_world_file_with_its_constants(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _world_file(tmp_path, "clishow/Grid-v0", constants=True)
    status, out, err = _run(capsys, "world", "show", str(path))
    assert status == 0, err
    assert f"file {path}" in out
    constants = out[out.index("CONSTANT") :].splitlines()
    assert constants[1].split() == ["corner", "6.0,8.0"]
    fields = [" ".join(line.split()) for line in out[out.index("FIELD") :].splitlines()]
    assert fields[1:4] == ["x 0 observation", "y 1 observation", "corner [2, 4) constant"]
    low = next(line for line in out.splitlines() if line.startswith("low "))
    assert low.split()[1] == "no" and "y < corner[0] - 4" in low


def test_an_unknown_world_is_refused_with_close_matches(
    capsys: pytest.CaptureFixture[str],
) -> None:
    status, out, err = _run(capsys, "world", "show", "gird")
    assert status == 1 and out == ""
    assert "unknown world 'gird'" in err and "did you mean 'grid'" in err


def test_train_takes_a_world_file_end_to_end(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from skillbank.skills.bundle import load_bundle

    path = _world_file(tmp_path, "clitrain/Grid-v0")
    out_zip = tmp_path / "p.zip"
    status, out, err = _run(
        capsys,
        "train",
        str(path),
        "F p",
        "--name",
        "reach_p",
        "--config",
        '{"n_updates": 20000, "eval_episodes": 20}',
        "-o",
        str(out_zip),
    )
    assert status == 0, err
    assert "reach_p: tabular_q on clitrain/Grid-v0" in out
    manifest = load_bundle(out_zip).manifest
    assert manifest.world_id == "clitrain/Grid-v0" and manifest.spec == "F p"
    # the file's world, not the built-in grid's: its predicates
    assert set(manifest.signature["predicates"]) == {"p", "low"}
    assert manifest.signature["predicates"]["p"]["definition"] == "5 < x & 7 < y"


def test_a_toml_path_that_is_no_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "missing.toml"
    status, _, err = _run(
        capsys, "train", str(missing), "F p", "--name", "x", "-o", str(tmp_path / "x.zip")
    )
    assert status == 1 and f"there is no world file {missing}" in err


@pytest.mark.parametrize(
    "argv",
    [
        ("skill", "find", "F p", "--world", "{file}"),
        ("compose", "--spec", "F p", "--world", "{file}"),
        ("skill", "list", "--world", "{file}"),
    ],
)
def test_commands_that_talk_to_a_server_refuse_a_world_file_saying_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: tuple[str, ...]
) -> None:
    path = _world_file(tmp_path, "cliremote/Grid-v0")
    status, out, err = _run(
        capsys, *(a.format(file=path) for a in argv), "--url", NOWHERE, "--token", "t"
    )
    assert status == 1 and out == ""
    assert f"{str(path)!r} is a world file" in err and "a world file is local" in err
    assert f"the registry at {NOWHERE}" in err and "SKILLBANK_WORLD_PATH" in err
    assert "cannot reach" not in err  # refused before any request


def test_a_local_command_filters_by_a_world_file_s_id(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _world_file(tmp_path, "clizoo/Grid-v0")
    status, out, err = _run(capsys, "zoo", "list", "--world", str(path), "--json")
    assert status == 0, err
    assert json.loads(out) == []  # no zoo skill is of the file's world


# ---- zoo register: the skills of worlds the server lacks are skipped, with the reason ----------


def _hide_worlds(monkeypatch: pytest.MonkeyPatch, app: FastAPI, hidden: set[str]) -> None:
    registry = app.state.registry
    listed = registry.list_worlds
    monkeypatch.setattr(
        registry, "list_worlds", lambda: tuple(w for w in listed() if w.id not in hidden)
    )


def test_zoo_register_skips_the_skills_of_worlds_the_server_lacks(
    app: FastAPI,
    live_server: str,
    secrets: dict[str, str],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    _hide_worlds(monkeypatch, app, {"skillbank/PlatesEE-v0"})
    conn = ["--url", live_server, "--token", secrets["write"]]
    status, out, err = _run(capsys, "zoo", "register", "traverse", "reach_green_joints", *conn)
    # a skill named on the command line and skipped: exit 1
    assert status == 1
    rows = out.splitlines()
    assert rows[0].split() == ["NAME", "VERSION", "STATUS"]
    assert [r.split() for r in rows[1:]] == [["reach_green_joints", "1", "registered"]]
    assert err.splitlines() == [
        "skipped traverse (skillbank/PlatesEE-v0): the registry does not know the world "
        "'skillbank/PlatesEE-v0': a world skillbank ships, made with pybullet, which the server "
        "lacks (install it there and restart it)"
    ]
    status, out, err = _run(capsys, "zoo", "register", "--json", *conn, "reach_green_joints")
    assert status == 0 and json.loads(out) == {
        "registered": [{"name": "reach_green_joints", "version": 1, "created": False}],
        "skipped": [],
    }


def test_zoo_register_of_all_skips_without_failing(
    app: FastAPI,
    live_server: str,
    secrets: dict[str, str],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from skillbank.zoo import zoo_entries

    entries = zoo_entries()
    _hide_worlds(monkeypatch, app, {e.world_id for e in entries})
    conn = ["--url", live_server, "--token", secrets["write"], "--json"]
    status, out, err = _run(capsys, "zoo", "register", *conn)
    data = json.loads(out)
    assert status == 0 and data["registered"] == []
    assert [s["name"] for s in data["skipped"]] == [e.name for e in entries]
    assert len(err.splitlines()) == len(entries)
    assert all(line.startswith("skipped ") for line in err.splitlines())


def test_the_advice_names_the_extra_that_installs_a_world_s_package(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import importlib.metadata

    from skillbank.cli_zoo import world_advice

    requires: list[Any] = ["numpy>=1.26", 'panda-gym>=3.0.7; extra == "panda"']
    monkeypatch.setattr(importlib.metadata, "requires", lambda name: requires)
    advice = world_advice("panda/Reach-v3")
    assert "made with panda_gym" in advice and "pip install 'skillbank[panda]' there" in advice
    assert "SKILLBANK_WORLD_PATH" in world_advice("lab/Unknown-v0")
