"""The README runs as written: its code blocks are executed, in the order a reader meets them.

Every fenced block of README.md has an info string, and the test refuses any other:

* ``python`` and ``sh``: executed, all of them in document order by one bash script in a
  scratch directory (python blocks as ``python - <<EOF``), so that a later block sees what an
  earlier one made: ``skillbank serve &`` starts a real server, ``export SKILLBANK_TOKEN=...``
  holds for the commands after it, the downloaded ``policy.zip`` is there for the runtime
  snippet. Only the port is chosen by the test (``SKILLBANK_PORT`` / ``SKILLBANK_URL``), so that
  parallel runs do not collide.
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


@pytest.mark.e2e
@pytest.mark.timeout(600)
def test_the_readme_runs_as_written(tmp_path: Path) -> None:
    blocks = [b for b in readme_blocks(README.read_text()) if b.kind in {"python", "sh"}]
    script = tmp_path / "readme.sh"
    script.write_text(readme_script(blocks))
    port = _free_port()
    env = {
        key: value
        for key, value in os.environ.items()
        if not key.startswith("SKILLBANK_") and key != "PYTHONPATH"
    }
    env.update(
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}",
        SKILLBANK_PORT=str(port),
        SKILLBANK_URL=f"http://127.0.0.1:{port}",
    )
    process = subprocess.Popen(
        ["bash", str(script)],
        cwd=tmp_path,
        env=env,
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
    assert (tmp_path / "phi1" / "README.md").is_file()
    assert (tmp_path / "report.xml").is_file()
    assert (tmp_path / "policy.zip").is_file()
