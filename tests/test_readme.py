"""The README runs as written: its code blocks are executed, in the order a reader meets them.

Every fenced block of README.md has an info string, and the test refuses any other:

* ``python`` and ``sh``: executed, all of them in document order by one bash script at the
  root of a copy of the repository (python blocks as ``python - <<EOF``), so that a later block
  sees what an earlier one made: ``skillbank serve &`` starts a real server, ``export
  SKILLBANK_TOKEN=...`` holds for the commands after it, the downloaded ``policy.zip`` is there
  for the runtime snippet. The script starts as a new shell would after ``make demo``: the
  copy's ``.venv`` is the environment running the tests, and the PATH does not hold its
  ``bin``, so the README must put it there itself. Only the port is chosen by the test
  (``SKILLBANK_PORT`` / ``SKILLBANK_URL``), so that parallel runs do not collide.
* ``sh setup``: ``make demo`` and ``make test``, which CI (``.ci/run``) runs itself; the test
  checks that it does.
* ``sh long``: training and benchmarks that take tens of minutes to hours. They cannot run in
  CI; the test checks that every script they name exists and that every command in them
  parses its arguments (each is run with ``--help``, or checked by ``bash -n``).
* ``text``: not code (a directory layout).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
KINDS = {"python", "sh", "sh setup", "sh long", "text"}


@dataclass(frozen=True)
class Block:
    kind: str
    code: str
    line: int


def readme_blocks(text: str) -> list[Block]:
    """The fenced code blocks of a Markdown text, with their info strings."""
    blocks: list[Block] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        match = re.match(r"^```(.*)$", lines[i])
        if match is None:
            i += 1
            continue
        start, kind, body = i + 1, match.group(1).strip(), []
        i += 1
        while i < len(lines) and lines[i] != "```":
            body.append(lines[i])
            i += 1
        if i == len(lines):
            raise AssertionError(f"README.md:{start}: the code block is never closed")
        blocks.append(Block(kind, "\n".join(body) + "\n", start))
        i += 1
    return blocks


def indented_code(text: str) -> list[int]:
    """Lines that start an indented (4-space) code block outside fences: none are allowed."""
    found, fenced, previous_blank = [], False, True
    for number, line in enumerate(text.splitlines(), 1):
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and line.startswith("    ") and line.strip() and previous_blank:
            found.append(number)
        previous_blank = not line.strip()
    return found


def test_every_block_is_fenced_with_a_known_kind() -> None:
    text = README.read_text()
    blocks = readme_blocks(text)
    assert {b.kind for b in blocks} <= KINDS, [(b.line, b.kind) for b in blocks]
    assert sum(b.kind in {"python", "sh"} for b in blocks) >= 3
    assert indented_code(text) == [], "indented code blocks are not checked: fence them"


def test_the_block_parser_sees_fences_and_info_strings() -> None:
    text = "a\n```sh long\nx --y\n```\n\n    not fenced\n```python\nprint(1)\n```\n"
    assert readme_blocks(text) == [Block("sh long", "x --y\n", 2), Block("python", "print(1)\n", 7)]
    assert indented_code(text) == [6]
    with pytest.raises(AssertionError, match="never closed"):
        readme_blocks("```sh\necho\n")


def test_setup_blocks_are_what_ci_runs() -> None:
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    setup = [b for b in readme_blocks(README.read_text()) if b.kind == "sh setup"]
    assert setup
    for block in setup:
        for line in block.code.splitlines():
            command = line.split("#", 1)[0].strip()
            if command:
                assert command in ci, f"README.md:{block.line}: CI does not run {command!r}"


def _commands(code: str) -> list[list[str]]:
    """The simple commands of a shell block (split on ``&&``, comments dropped)."""
    commands = []
    for line in code.splitlines():
        line = line.split(" #", 1)[0].strip()
        for part in line.split("&&"):
            if part.strip():
                commands.append(shlex.split(part))
    return commands


def test_long_blocks_name_real_scripts_and_parse_their_arguments() -> None:
    long_blocks = [b for b in readme_blocks(README.read_text()) if b.kind == "sh long"]
    assert long_blocks
    python = Path(sys.executable)
    for block in long_blocks:
        for argv in _commands(block.code):
            where = f"README.md:{block.line}: {shlex.join(argv)}"
            if argv[0] == "bash":
                script = ROOT / argv[1]
                assert script.is_file(), where
                assert subprocess.run(["bash", "-n", str(script)]).returncode == 0, where
                continue
            assert argv[0].endswith("python"), f"{where}: not a python or bash command"
            script = ROOT / argv[1]
            assert script.is_file(), where
            done = subprocess.run(
                [str(python), str(script), *argv[2:], "--help"],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=120,
            )
            assert done.returncode == 0, f"{where}\n{done.stderr}"
            for option in (a for a in argv[2:] if a.startswith("--")):
                assert option.split("=")[0] in done.stdout, f"{where}: no option {option}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def readme_script(blocks: list[Block]) -> str:
    """One bash script running the executable blocks in order; python blocks as heredocs."""
    parts = [
        "set -euo pipefail",
        # whatever a block starts in the background is stopped when the script ends
        "trap 'kill $(jobs -p) 2>/dev/null || true; wait || true' EXIT",
    ]
    for block in blocks:
        parts.append(f"echo '>>> README.md:{block.line}' >&2")
        if block.kind == "python":
            assert "README_PY" not in block.code
            parts.append(f"python - <<'README_PY'\n{block.code}README_PY")
        elif block.kind == "sh":
            parts.append(block.code)
    return "\n".join(parts) + "\n"


#: The environment the tests run in: what ``make demo`` made ``.venv``.
VENV = Path(sys.prefix)


def _venv_bins() -> set[Path]:
    """The environment's ``bin`` directory, as written and as resolved."""
    bin_dir = Path(sys.executable).parent
    return {bin_dir, bin_dir.resolve(), (VENV / "bin"), (VENV / "bin").resolve()}


def path_without_venv(path: str) -> str:
    """``path`` (a PATH value) without the environment's ``bin`` directory."""
    bins = {str(b) for b in _venv_bins()}
    kept = [p for p in path.split(os.pathsep) if p and str(Path(p)) not in bins]
    kept = [p for p in kept if str(Path(p).resolve()) not in bins]
    return os.pathsep.join(kept)


def repository_copy(dest: Path) -> Path:
    """A copy of the repository's files (those git tracks or would track) at ``dest``, with
    ``.venv`` a link to the environment running the tests."""
    dest.mkdir(parents=True, exist_ok=True)
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout.split(b"\0")
    for name in (n.decode() for n in listed if n):
        source = ROOT / name
        if source.is_file() and not source.is_symlink():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    (dest / ".venv").symlink_to(VENV, target_is_directory=True)
    # compiled as a checkout that has run is: every process of the script would otherwise
    # compile the package anew (PYTHONDONTWRITEBYTECODE keeps it from caching), and a server
    # started with ``skillbank serve &`` would take longer to answer than clients wait for it
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", str(dest / "skillbank")],
        check=True,
        capture_output=True,
    )
    return dest


def readme_env(copy: Path, port: int) -> dict[str, str]:
    """The script's environment: a new shell's, without the environment's ``bin`` on PATH.

    ``PYTHONPATH`` names the copy, so that the installed ``skillbank`` command runs the
    copy's code, as an editable install of the checkout (``make install``) would.
    """
    env = {
        key: value
        for key, value in os.environ.items()
        if not key.startswith("SKILLBANK_") and key not in {"PYTHONPATH", "VIRTUAL_ENV"}
    }
    env.update(
        PATH=path_without_venv(env.get("PATH", "/usr/bin:/bin")),
        PYTHONPATH=str(copy),
        SKILLBANK_PORT=str(port),
        SKILLBANK_URL=f"http://127.0.0.1:{port}",
    )
    return env


def test_the_script_starts_without_the_venv_on_its_path(tmp_path: Path) -> None:
    env = readme_env(tmp_path, 8000)
    for entry in env["PATH"].split(os.pathsep):
        assert Path(entry).resolve() not in {b.resolve() for b in _venv_bins()}, entry
    found = shutil.which("skillbank", path=env["PATH"])
    assert found is None or Path(found).resolve().parent not in {b.resolve() for b in _venv_bins()}
    assert "VIRTUAL_ENV" not in env
    assert path_without_venv(f"/usr/bin{os.pathsep}{Path(sys.executable).parent}") == "/usr/bin"


def test_the_readme_puts_the_venv_on_the_path_before_its_first_command() -> None:
    blocks = [b for b in readme_blocks(README.read_text()) if b.kind in {"python", "sh"}]
    first = blocks[0]
    assert first.kind == "sh", f"README.md:{first.line}: the first block to run is {first.kind}"
    sourced = [argv for argv in _commands(first.code) if argv[:1] in (["."], ["source"])]
    assert [".venv/bin/activate"] in [argv[1:2] for argv in sourced], (
        f"README.md:{first.line}: the first block does not activate .venv"
    )


def test_the_copy_holds_the_repository_and_links_the_venv(tmp_path: Path) -> None:
    copy = repository_copy(tmp_path)
    assert (copy / "README.md").read_text() == README.read_text()
    assert (copy / "skillbank" / "__init__.py").is_file()
    assert (copy / ".venv" / "bin" / "activate").is_file()
    done = subprocess.run(
        ["bash", "-c", ". .venv/bin/activate && command -v skillbank python"],
        cwd=copy,
        env=readme_env(copy, _free_port()),
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert [Path(p).name for p in done.stdout.split()] == ["skillbank", "python"]


@pytest.mark.e2e
@pytest.mark.timeout(600)
def test_the_readme_runs_as_written(tmp_path: Path) -> None:
    blocks = [b for b in readme_blocks(README.read_text()) if b.kind in {"python", "sh"}]
    copy = repository_copy(tmp_path / "repo")
    script = tmp_path / "readme.sh"
    script.write_text(readme_script(blocks))
    process = subprocess.Popen(
        ["bash", str(script)],
        cwd=copy,
        env=readme_env(copy, _free_port()),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        output, _ = process.communicate(timeout=540)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 0, output[-6000:]
    # what the blocks promise, seen in their output
    assert "satisfied: True" in output, output[-3000:]
    assert "ONNX acts as torch: True" in output, output[-3000:]
    assert (copy / "phi1" / "README.md").is_file()
    assert (copy / "report.xml").is_file()
    assert (copy / "policy.zip").is_file()
