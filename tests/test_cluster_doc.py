"""docs/cluster.md runs as written: its ``sh`` blocks, in order, start a Ray head and a second
node on this machine (one CPU each, token authentication on), a server on PostgreSQL with the
Ray executor, and train a skill of several seeds on them.

Only addresses are chosen by the test, so that parallel runs do not collide: the head's
(``127.0.0.1:6379`` in the text), the database's (a fresh PostgreSQL database for the text's
URL) and the server's port (``SKILLBANK_PORT`` / ``SKILLBANK_URL``); Ray's files go to a
directory of the test's (``RAY_TMPDIR``). Every process the blocks start runs in the script's
own process group, which the test stops at the end (``ray stop`` would stop every Ray process
on the machine). ``yaml`` blocks are parsed, ``sh elsewhere`` blocks (meant for the machines
of a real cluster) checked by ``bash -n``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml
from backends import create_pg_database, drop_pg_database, fresh_database_name, postgres_available
from serving import free_port
from test_readme import readme_blocks

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "cluster.md"
HEAD = "127.0.0.1:6379"
DATABASE = "postgresql+psycopg://postgres@127.0.0.1:5432/skillbank"
KINDS = {"sh", "sh elsewhere", "yaml"}


def test_every_block_has_a_known_kind_and_the_others_parse() -> None:
    blocks = readme_blocks(DOC.read_text())
    assert blocks and {b.kind for b in blocks} <= KINDS, {b.kind for b in blocks}
    for block in blocks:
        if block.kind == "yaml":
            assert isinstance(yaml.safe_load(block.code), dict)
        elif block.kind == "sh elsewhere":
            subprocess.run(["bash", "-n"], input=block.code, text=True, check=True)
    text = "".join(b.code for b in blocks if b.kind == "sh")
    assert HEAD in text and DATABASE in text  # what the test substitutes is there


def _script(head: str, database: str) -> str:
    parts = ["set -euo pipefail", "trap 'kill $(jobs -p) 2>/dev/null || true; wait || true' EXIT"]
    for block in readme_blocks(DOC.read_text()):
        if block.kind == "sh":
            parts.append(f"echo '>>> docs/cluster.md:{block.line}' >&2")
            parts.append(block.code.replace(HEAD, head).replace(DATABASE, database))
    return "\n".join(parts) + "\n"


@pytest.mark.e2e
@pytest.mark.ray
@pytest.mark.xdist_group("ray_cluster")
@pytest.mark.timeout(900)
def test_the_cluster_doc_runs_as_written() -> None:
    if not postgres_available():
        if os.environ.get("SKILLBANK_REQUIRE_POSTGRES"):
            pytest.fail("PostgreSQL not reachable (required in CI)")
        pytest.skip("PostgreSQL not reachable")
    name = fresh_database_name("clusterdoc")
    database = create_pg_database(name)
    work = Path(tempfile.mkdtemp(prefix="sbdoc-"))  # short: Ray's socket paths have a limit
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("SKILLBANK_", "RAY_"))}
    env.update(
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}",
        PYTHONPATH=str(ROOT),  # the Ray workers import skillbank from this checkout
        SKILLBANK_PORT=str(port),
        SKILLBANK_URL=f"http://127.0.0.1:{port}",
        RAY_TMPDIR=str(work / "ray"),
    )
    (work / "ray").mkdir()
    script = work / "cluster.sh"
    script.write_text(_script(f"127.0.0.1:{free_port()}", database))
    process = subprocess.Popen(
        ["bash", str(script)],
        cwd=work,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        output, _ = process.communicate(timeout=840)
    finally:
        with contextlib.suppress(ProcessLookupError):  # the Ray nodes the blocks started
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        shutil.rmtree(work, ignore_errors=True)
        drop_pg_database(name)
    assert process.returncode == 0, output[-6000:]
    assert "registered reach_rg@1 (training " in output, output[-3000:]
    assert "the best of 3)" in output, output[-3000:]
