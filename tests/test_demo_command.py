"""The demo's closing message names a ``skillbank`` command a new shell can run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from skillbank.demo.case import skillbank_command

ROOT = Path(__file__).resolve().parents[1]


def test_the_demo_names_the_command_beside_its_interpreter(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    bin_dir = Path(sys.executable).parent
    path = os.pathsep.join(
        p for p in os.environ.get("PATH", "").split(os.pathsep) if p and Path(p) != bin_dir
    )
    monkeypatch.setenv("PATH", path)
    monkeypatch.chdir(ROOT)
    command = skillbank_command()
    assert command != "skillbank"  # not on this PATH: the path to the installed one
    assert Path(command).resolve() == (bin_dir / "skillbank").resolve()
    done = subprocess.run(
        [command, "serve", "--help"],
        cwd=ROOT,
        env={**os.environ, "PATH": path, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "--port" in done.stdout


def test_the_demo_says_skillbank_when_the_path_finds_it(monkeypatch: pytest.MonkeyPatch) -> None:
    bin_dir = Path(sys.executable).parent
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}")
    assert skillbank_command() == "skillbank"
