"""Benchmark: composition latency through the API, composed-Q throughput, extraction speed.

Run: ``.venv/bin/python bench/compose.py [--breakdown] [--repeats N] [--latency-only]
[--first-only] [--later N] [--rounds R] [--baseline-src DIR]``. Prints

0. the first composition after a server starts against later ones: ``skillbank serve`` started
   as a process of its own on a fresh SQLite registry, two grid skills registered and their
   registration jobs (each skill's own exact figures, ``skill_exact``) waited for, then the
   first two-skill composition and ``--later`` (10) more of the same skills timed; the ratio
   of the first to the median of the later ones (``--first-only``: this section alone;
   ``--rounds R``: R times; ``--baseline-src DIR``: each time also with a server of another
   checkout's code, e.g. one without the registration jobs);
1. ``POST /api/v1/compositions`` to composed-policy-ready latency for 2, 4 and 8 grid-world
   skills (a registry served on loopback with SQLite and its in-process worker; the exact
   optimality report is included in the work, as the API does it by default); with
   ``--breakdown``, where that time goes, stage by stage (median ms over the repeats). The
   median is that of repeated compositions of the same skills; the ``first`` column is the
   first composition of each size, whose skills' own exact figures the registrations' jobs
   computed (when the jobs have not run yet, the composition computes them);
2. composed-Q evaluation of a batch of 4096 states for k = 1, 2, 4, 8 critics against a single
   critic's cost measured in the same run (target: at most k times the single cost);
3. policy-extraction updates per second against the frozen composed critic of
   ``traverse & interrupt`` on the plates worlds (networks 300-200-100, batch 256).
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import torch

from skillbank.automata import to_fspa
from skillbank.automata.product import product
from skillbank.client import Client
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.extract import ExtractionConfig, extract_actor
from skillbank.demo.server import serve
from skillbank.registry import Database, migrate, tokens
from skillbank.sim.signatures import grid_signature, plates_signature
from skillbank.skills.bundle import save_bundle
from skillbank.skills.config import TabularQConfig
from skillbank.skills.critics import MLPQCritic
from skillbank.skills.skill import to_bundle, train_skill
from skillbank.spec import parse

GRID_SPECS = {
    "reach_r": "F r",
    "reach_g": "F g",
    "reach_b": "F b",
    "r_then_g": "F(r & F g)",
    "g_then_b": "F(g & F b)",
    "b_then_r": "F(b & F r)",
    "r_and_g": "F r & F g",
    "g_then_r": "F(g & F r)",
}


#: The stages of a composition job, each timed by wrapping the function that does it
#: (``owner`` module or class, attribute): the stages do not overlap one another.
JOB_STAGES: tuple[tuple[str, str, str], ...] = (
    ("load bundles", "skillbank.workers.composition_job", "load_operand_bundle"),
    ("progress writes", "skillbank.workers.handlers:JobContext", "progress"),
    ("skills from bundles", "skillbank.compose.service", "skill_from_bundle"),
    ("product automaton", "skillbank.compose.service", "_build_product"),
    ("composed critic", "skillbank.compose.service", "ComposedCritic"),
    ("exact report", "skillbank.compose.service", "_exact_figures"),
    ("package policy", "skillbank.compose.service", "policy_bundle_bytes"),
    ("store policy", "skillbank.registry.compositions:CompositionStore", "record_success"),
)


class Stages:
    """Wall time of the stages of one request: the job's stages (:data:`JOB_STAGES`) and the
    moments the composition was queued, its job claimed and marked succeeded."""

    def __init__(self) -> None:
        self.spent: dict[str, float] = defaultdict(float)
        self.marks: dict[str, float] = {}
        self._undo: list[Callable[[], None]] = []

    def _patch(self, target: str, attr: str, after: Callable[[float, float, Any], None]) -> None:
        import importlib

        module, _, cls = target.partition(":")
        owner = importlib.import_module(module)
        if cls:
            owner = getattr(owner, cls)
        original = getattr(owner, attr, None)
        if original is None:  # a stage this version of the code does not have
            return

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            result = original(*args, **kwargs)
            after(start, time.perf_counter(), result)
            return result

        setattr(owner, attr, timed)
        self._undo.append(lambda: setattr(owner, attr, original))

    @contextmanager
    def installed(self) -> Iterator[Stages]:
        """Wrap the stages' functions while the block runs."""
        for stage, target, attr in JOB_STAGES:
            self._patch(target, attr, self._adder(stage))
        self._patch(
            "skillbank.registry.compositions:CompositionStore",
            "create_or_get",
            self._marker("queued"),
        )
        self._patch("skillbank.registry.jobs:JobStore", "claim", self._marker("claimed"))
        self._patch("skillbank.registry.jobs:JobStore", "succeed", self._marker("succeeded"))
        try:
            yield self
        finally:
            for undo in reversed(self._undo):
                undo()
            self._undo.clear()

    def _adder(self, stage: str) -> Callable[[float, float, Any], None]:
        def add(start: float, end: float, _result: Any) -> None:
            self.spent[stage] += end - start

        return add

    def _marker(self, mark: str) -> Callable[[float, float, Any], None]:
        def note(_start: float, end: float, result: Any) -> None:
            if result is not None:  # a claim that found no job is no mark
                self.marks[mark] = end

        return note

    def reset(self) -> None:
        """Forget the previous request's figures."""
        self.spent.clear()
        self.marks.clear()

    def row(self, start: float, posted: float, seen: float) -> dict[str, float]:
        """The request's stages in seconds: POST round trip, queue wait, the job's stages,
        the rest of the job, the client's delay in seeing the success, and the total."""
        m = self.marks
        out = {"POST round trip": posted - start, "queued -> claimed": m["claimed"] - m["queued"]}
        job = {stage: self.spent.get(stage, 0.0) for stage, _, _ in JOB_STAGES}
        out.update(job)
        out["job: rest"] = m["succeeded"] - m["claimed"] - sum(job.values())
        out["succeeded -> client sees it"] = seen - m["succeeded"]
        out["total"] = seen - start
        return out


def print_breakdown(rows: dict[int, list[dict[str, float]]]) -> None:
    """The median of each stage per number of skills, in ms."""
    ks = sorted(rows)
    print(f"   {'stage (median ms)':<28}" + "".join(f"{f'k={k}':>9}" for k in ks))
    for stage in rows[ks[0]][0]:
        cells = "".join(f"{1e3 * statistics.median(r[stage] for r in rows[k]):>9.1f}" for k in ks)
        print(f"   {stage:<28}{cells}")


def _grid_skill(tmp: Path, name: str) -> Path:
    path = tmp / f"{name}.zip"
    config = TabularQConfig(n_updates=300_000, seed=0)
    save_bundle(to_bundle(train_skill("grid", GRID_SPECS[name], config), name), path)
    return path


@contextmanager
def _server_process(database_url: str, src: str | None = None) -> Iterator[tuple[str, int]]:
    """``skillbank serve`` (one process, one job thread) in a process of its own, of the code
    in ``src`` (a checkout; this one by default); its URL and pid."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    env = {**os.environ, "SKILLBANK_DATABASE_URL": database_url, "SKILLBANK_WORKERS": "1"}
    here = Path(src).resolve() if src is not None else Path.cwd()
    env["PYTHONPATH"] = str(here)  # and the working directory: `-m` puts it first on the path
    command = [sys.executable, "-m", "skillbank.cli", "serve", "--workers", "1"]
    proc = subprocess.Popen(
        [*command, "--port", str(port), "--log-level", "warning"], env=env, cwd=here
    )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise SystemExit("the server did not start")
            try:
                if httpx.get(f"{url}/api/v1/healthz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        yield url, proc.pid
    finally:
        proc.terminate()
        proc.wait(timeout=60)


def _task_ns(task: Path) -> int:
    try:
        return int((task / "schedstat").read_text().split()[0])
    except FileNotFoundError:  # the thread ended meanwhile
        return 0


def _cpu_s(pid: int) -> float:
    """CPU seconds a process's threads have run so far: the sum of their scheduler statistics
    (nanoseconds; threads that have ended, such as a finished job's heartbeat, which sleeps,
    drop out), or user + system time in clock ticks (10 ms) where the kernel keeps none."""
    if Path(f"/proc/{pid}/schedstat").is_file():
        return sum(_task_ns(task) for task in Path(f"/proc/{pid}/task").iterdir()) / 1e9
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _composed(client: Client, pid: int, formula: str, alpha: float) -> tuple[float, float]:
    """Seconds from ``POST /compositions`` to its policy ready, and the server's CPU seconds."""
    cpu, start = _cpu_s(pid), time.perf_counter()
    answer = client.compose(formula, method="soft", options={"alpha": alpha})
    if answer.job is not None:
        client.wait_job(answer.job.id, poll=0.02)
    seen, used = time.perf_counter() - start, _cpu_s(pid) - cpu
    if client.get_composition(answer.composition.id).status != "succeeded":
        raise SystemExit(f"composition {formula} failed")
    return seen, used


def first_after_start(later: int = 10, src: str | None = None) -> None:
    where = f" (server from {src})" if src else ""
    print(f"0. first composition after the server starts vs later ones (2 grid skills){where}")
    with tempfile.TemporaryDirectory() as tmp:
        names = ["reach_r", "reach_g"]
        paths = [_grid_skill(Path(tmp), n) for n in names]
        url_db = f"sqlite:///{tmp}/first.db"
        db = Database(url_db)
        migrate.upgrade(db)
        secret, _ = tokens.create_token(db, ["read", "write"], "bench")
        db.dispose()
        with (
            _server_process(url_db, src) as (url, pid),
            closing(Client(url, token=secret)) as client,
        ):
            for path in paths:
                client.register_skill(path)
            # the registrations' jobs: each skill's own exact figures, kept in the server
            jobs = httpx.get(
                f"{url}/api/v1/jobs",
                params={"kind": "skill_exact"},
                headers={"Authorization": f"Bearer {secret}"},
            ).json()["data"]
            states = [client.wait_job(j["id"], poll=0.02).status for j in jobs]
            print(f"   registration jobs: {len(jobs)} ({', '.join(states) or 'none'})")
            formula = " & ".join(names)
            # a different alpha each time, so that no earlier composition is reused
            first = _composed(client, pid, formula, 0.1)
            rest = [_composed(client, pid, formula, 0.11 + 0.01 * i) for i in range(later)]
    for i, what in enumerate(("wall", "server CPU")):
        median = statistics.median(r[i] for r in rest)
        print(
            f"   {what:<10}  first {first[i]:.3f} s; later (n={later}): median {median:.3f} s, "
            f"min {min(r[i] for r in rest):.3f} s; first / median {first[i] / median:.2f} "
            "(target: at most 1.30)"
        )


def latency(repeats: int = 3, breakdown: bool = False) -> None:
    print("1. POST /compositions -> policy ready (grid world, SQLite, in-process worker)")
    stages = Stages()
    rows: dict[int, list[dict[str, float]]] = {}
    with (
        tempfile.TemporaryDirectory() as tmp,
        serve(f"sqlite:///{tmp}/bench.db") as (url, token),
        closing(Client(url, token=token)) as client,
    ):
        config = TabularQConfig(n_updates=300_000, seed=0)
        for name, spec in GRID_SPECS.items():
            path = Path(tmp) / f"{name}.zip"
            save_bundle(to_bundle(train_skill("grid", spec, config), name), path)
            client.register_skill(path)
        names = list(GRID_SPECS)
        # "first": the first composition of k skills; the registrations' jobs computed the
        # skills' own exact figures, unless the composition came before they ran
        print(
            f"   {'skills':>6}  {'product states':>14}  {'median s':>9}  {'min s':>7}  "
            f"{'first s':>7}"
        )
        for k in (2, 4, 8):
            times, states = [], 0
            rows[k] = []
            for r in range(repeats):
                # a different alpha each time, so that no earlier composition is reused
                formula, options = " & ".join(names[:k]), {"alpha": 0.1 + 0.01 * r}
                stages.reset()
                with stages.installed() if breakdown else _nothing():
                    start = time.perf_counter()
                    answer = client.compose(formula, method="soft", options=options)
                    posted = time.perf_counter()
                    if answer.job is not None:
                        client.wait_job(answer.job.id, poll=0.02)
                    seen = time.perf_counter()
                times.append(seen - start)
                comp = client.get_composition(answer.composition.id)
                if comp.status != "succeeded":
                    raise SystemExit(f"composition failed: {comp.error}")
                if breakdown:
                    rows[k].append(stages.row(start, posted, seen))
                states = (comp.product or {})["n_states"]
            print(
                f"   {k:>6}  {states:>14}  {statistics.median(times):>9.3f}  {min(times):>7.3f}  "
                f"{times[0]:>7.3f}"
            )
    if breakdown:
        print_breakdown(rows)


@contextmanager
def _nothing() -> Iterator[None]:
    yield


def throughput(batch: int = 4096, rounds: int = 30) -> None:
    print(f"2. composed-Q evaluation, batch {batch} (DQN-style critics, 64-64, one thread)")
    torch.set_num_threads(1)
    sig = grid_signature()
    fspas = [to_fspa(parse(text, sig), sig) for text in GRID_SPECS.values()]
    critics = [MLPQCritic(2, f.n_states, 5, [64, 64]) for f in fspas]
    rng = np.random.default_rng(0)
    obs = rng.integers(0, [8, 10], size=(batch, 2)).astype(np.float32)
    singles = [rng.integers(0, f.n_states, size=batch) for f in fspas]
    print(
        f"   {'k':>3}  {'composed ms':>11}  {'single ms':>9}  {'ratio':>6}  {'target':>6}"
        f"  {'k critics alone ms':>18}"
    )
    for k in (1, 2, 4, 8):
        prod = product(fspas[:k], " & ".join(map(str, range(k))))
        composed = ComposedCritic(critics[:k], prod, "max")
        qs = rng.choice(np.array(prod.non_terminal_states()), size=batch)
        composed.q_values(obs, qs)  # tabulate the product states once
        # Interleaved rounds, best of each: both sides see the same machine load.
        single_t, composed_t, alone_t = [], [], []
        for _ in range(rounds):
            start = time.perf_counter()
            critics[0].q_values(obs, singles[0])
            single_t.append(time.perf_counter() - start)
            start = time.perf_counter()
            composed.q_values(obs, qs)
            composed_t.append(time.perf_counter() - start)
            start = time.perf_counter()
            for i in range(k):
                critics[i].q_values(obs, singles[i])
            alone_t.append(time.perf_counter() - start)
        c, s1, alone = min(composed_t), min(single_t), min(alone_t)
        print(
            f"   {k:>3}  {1e3 * c:>11.2f}  {1e3 * s1:>9.2f}  {c / s1:>6.2f}  {k:>6}"
            f"  {1e3 * alone:>18.2f}"
        )


def extraction(updates: int = 300) -> None:
    print("3. extraction updates/s, traverse & interrupt, networks 300-200-100, batch 256")
    from skillbank.skills.critics import TwinQCritic

    sig = plates_signature()
    specs = ["F(psi_r & F(psi_g & F psi_b))", "(hand_in_sight -> F psi_h) U psi_b"]
    fspas = [to_fspa(parse(text, sig), sig) for text in specs]
    prod = product(fspas, "0 & 1")
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.5, 0.8, size=(20_000, 22)).astype(np.float32)
    for world, action_dim in (("PlatesEE-v0", 3), ("Plates-v0", 7)):
        critics = [
            TwinQCritic(
                22,
                f.n_states,
                action_dim,
                [300, 200, 100],
                -np.ones(action_dim),
                np.ones(action_dim),
            )
            for f in fspas
        ]
        composed = ComposedCritic(critics, prod, "max")
        for objective in ("ddpg", "sac"):
            config = ExtractionConfig(updates=updates, objective=objective)
            _, record = extract_actor(
                composed, obs, [-1.0] * action_dim, [1.0] * action_dim, config
            )
            print(f"   {world:<12} {objective:<5} {record.updates_per_second:7.1f} updates/s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--breakdown", action="store_true", help="time each stage of section 1")
    parser.add_argument("--repeats", type=int, default=3, help="requests per size in section 1")
    parser.add_argument("--latency-only", action="store_true", help="run sections 0 and 1 only")
    parser.add_argument("--first-only", action="store_true", help="run section 0 only")
    parser.add_argument("--later", type=int, default=10, help="later compositions in section 0")
    parser.add_argument(
        "--baseline-src",
        metavar="DIR",
        help="section 0 also against a server of another checkout's code, alternated",
    )
    parser.add_argument("--rounds", type=int, default=1, help="runs of section 0 (each side)")
    args = parser.parse_args()
    for _ in range(max(args.rounds, 1)):
        first_after_start(max(args.later, 1))
        if args.baseline_src:
            first_after_start(max(args.later, 1), args.baseline_src)
    if args.first_only:
        raise SystemExit(0)
    latency(args.repeats, args.breakdown)
    if not args.latency_only:
        throughput()
        extraction()
