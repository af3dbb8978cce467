"""Benchmark: trainings of several seeds on a two-node Ray cluster against one node, in one run.

Run (CPU-heavy: it keeps two cores busy for an hour; run it on a quiet machine)::

    .venv/bin/python bench/cluster.py --budget 6000 --seeds 0,1,2,3 --rounds 2 --lose-node

Four phases, all on this machine:

* **ceiling**: the same trainings (SAC with the zoo's settings, ``PLATES_SAC``, on
  ``reach_green`` = ``F psi_g`` in PlatesEE-v0, each followed by its selection validation of
  ``--select-episodes`` episodes) as two plain processes side by side, no Ray, no server: each
  process trains half the seeds one after the other. Its wall time is the best two cores do.
* **one node**: a Ray head of one CPU, a server on PostgreSQL with the Ray executor
  (``SKILLBANK_WORKERS=2``, checkpoints every ``--checkpoint-steps``), the training of all the
  seeds posted and followed to its registered version (looked at every ``--poll`` seconds
  through one connection; the wall runs from the post to the last job's end as the server
  recorded it), with each job's time from its claim to its run's start and the CPU seconds
  each kind of process spent meanwhile.
* **two nodes**: the same with a second node of one CPU joined (``ray start --address``).
* **paired**: the trainings as jobs on one node of one CPU, one at a time
  (``SKILLBANK_WORKERS=1``), and, started with the post, the same trainings in one plain
  process on the other CPU: both run in the same minutes, so a change of the machine's speed
  (which moves the other phases by 10% and more from one to the next here) falls on both.

Each of ``--rounds`` rounds runs the phases ``--phases`` names, in an order rotated from round
to round, so that a slow change of the machine's load falls on every phase; every ratio is
taken within one round, and the load average is printed beside each phase. Per round it
prints the speed-up of two nodes over one, the two nodes' share of the ceiling, and the
overhead of a training as a job twice: the jobs' time (claimed to finished: the Ray task's
start, the checkpoints, the candidate, the registration) on two nodes against the ceiling's
plain processes' time for the same trainings (on one node of one CPU the second job in flight
waits in Ray's queue, so its jobs' time is not the work's), and the paired phase's jobs'
time against its plain process's; then the medians over the rounds. With ``--lose-node``, one
more two-node training whose second node is killed (its process group and the workers it
started) once a seed on it saved a checkpoint and went ``--lost-steps`` past it: the time from
the kill to that seed's next attempt, the steps done again, the wall time. Then a
``--episodes``-episode validation of the zoo's ``reach_green`` on the two-node cluster (Ray
tasks, two chunks) against one process, and whether the per-episode outcomes are identical.

The machine's speed drifts (the same four trainings took 526 CPU seconds in one phase and
720 in the next here), which moves a ratio of walls taken minutes apart. So each phase also
prints the CPU seconds its trainings took (the plain processes' own count; the Ray workers'
from ``/proc``) and the share of its CPUs they kept busy, and each round gives the two nodes'
trainings' CPU seconds per wall second against the ceiling's: how fully the cluster keeps
the cores at the trainings, whatever their speed then. It counts work done as CPU spent, so
it would miss a training that costs more CPU as a job; the paired phase shows whether one
does (the two sides' CPU seconds in the same minutes).

Ray starts its workers at niceness 15 (``RAY_worker_niceness``), below the server, the
database and Ray's own daemons, while the ceiling's plain processes run at 0; each cluster
phase prints the niceness its workers ran at, and ``--worker-niceness N`` starts every node's
workers at N.

The cluster is started with ``tests/ray_cluster.py`` (token authentication on; every node
stopped by its processes at the end, never with ``ray stop``). PostgreSQL must answer at
``SKILLBANK_TEST_POSTGRES_URL`` (default ``postgresql+psycopg://postgres@127.0.0.1:5432/test``);
a fresh database is made and dropped for each cluster phase.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

WORLD = "skillbank/PlatesEE-v0"
SPEC = "F psi_g"

_PLAIN = """
import json, sys, time
import torch
torch.set_num_threads(1)
from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.skills.config import PLATES_SAC, SACConfig
from skillbank.skills.skill import to_bundle, train_skill
budget, episodes, seeds = int(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3])
walls = []
for seed in seeds:
    start = time.perf_counter()
    config = SACConfig(budget=budget, seed=seed, eval_episodes=10, **PLATES_SAC)
    skill = train_skill("skillbank/PlatesEE-v0", "F psi_g", config)
    options = ValidationOptions(episodes=episodes, seed=100_000, n_envs=min(episodes, 8))
    validate_policy(skill_policy_bytes(to_bundle(skill, "reach_green")), options)
    walls.append(time.perf_counter() - start)
print(json.dumps({"walls": walls, "cpu": time.process_time()}))
"""


def plain(args: argparse.Namespace, seeds: list[int]) -> subprocess.Popen[str]:
    """A plain process (no Ray, no server) training ``seeds`` one after the other, each
    followed by its selection validation; :func:`walls` reads its trainings' walls and CPU."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [
            sys.executable,
            "-c",
            _PLAIN,
            str(args.budget),
            str(args.select_episodes),
            json.dumps(seeds),
        ],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )


def walls(proc: subprocess.Popen[str]) -> tuple[list[float], float]:
    """Each training's wall in a :func:`plain` process, once it ended, and the CPU seconds the
    process took (its imports too, as the ceiling's wall holds them)."""
    out, _ = proc.communicate()
    if proc.returncode != 0:
        raise RuntimeError("a plain training process failed")
    found = json.loads(out.strip().splitlines()[-1])
    return [float(w) for w in found["walls"]], float(found["cpu"])


def ceiling(args: argparse.Namespace, seeds: list[int]) -> tuple[float, list[float], float]:
    """The trainings as two plain processes side by side: (wall, each training's wall, the
    processes' CPU seconds)."""
    start = time.perf_counter()
    procs = [plain(args, half) for half in (seeds[0::2], seeds[1::2]) if half]
    ran = [walls(proc) for proc in procs]
    each = [wall for some, _ in ran for wall in some]
    return time.perf_counter() - start, each, sum(cpu for _, cpu in ran)


#: the kind of the processes that run the jobs
JOBS = "Ray workers (the jobs)"

#: process kinds by a piece of their command line, first match wins
_KINDS = (
    ("DashboardAgent", "Ray dashboard agents"),
    ("dashboard/agent.py", "Ray dashboard agents"),
    ("RuntimeEnvAgent", "Ray runtime-env agents"),
    ("runtime_env/agent", "Ray runtime-env agents"),
    ("ray::", JOBS),
    ("raylet", "raylets"),
    ("gcs_server", "Ray GCS"),
    ("log_monitor", "Ray log monitors"),
    ("monitor.py", "Ray autoscaler monitor"),
    ("skillbank.cli", "the server"),
    ("postgres", "PostgreSQL"),
)


def by_kind() -> dict[int, tuple[str, Any]]:
    """Every process on this machine (``tests/ray_cluster.processes``) with its kind:
    :data:`_KINDS` by its program, or by its command line for a Python one; "bench" for this
    one, "other"."""
    from ray_cluster import processes

    found: dict[int, tuple[str, Any]] = {}
    for pid, process in processes().items():
        # a raylet's arguments name the agents' command lines: a binary goes by its program
        program = Path(process.command.split(" ", 1)[0]).name
        named = process.command if program.startswith("python") else program
        kind = next((k for piece, k in _KINDS if piece in named), "other")
        found[pid] = ("bench" if pid == os.getpid() else kind, process)
    return found


def cpu_spent(
    before: dict[int, tuple[str, Any]], now: dict[int, tuple[str, Any]]
) -> dict[str, float]:
    """CPU seconds by process kind from ``before`` to ``now`` (two :func:`by_kind`); a
    process that ended meanwhile is not counted."""
    spent: dict[str, float] = {}
    for pid, (kind, process) in now.items():
        earlier = before[pid][1].cpu if pid in before else 0.0
        spent[kind] = spent.get(kind, 0.0) + process.cpu - earlier
    return dict(sorted(spent.items(), key=lambda item: -item[1]))


def _body(args: argparse.Namespace, seeds: list[int], name: str) -> dict[str, Any]:
    from skillbank.skills.config import PLATES_SAC

    return {
        "world": WORLD,
        "spec": SPEC,
        "name": name,
        "algorithm": "sac",
        "budget": args.budget,
        "config": {**PLATES_SAC, "eval_episodes": 10},
        "seeds": seeds,
        "validate": {"episodes": args.select_episodes, "seed": 100_000, "n_envs": 8},
    }


def on_cluster(
    args: argparse.Namespace,
    seeds: list[int],
    nodes: int,
    name: str,
    lose_node: bool = False,
    workers: int = 2,
    beside: Callable[[], None] | None = None,
) -> tuple[float, float, dict[str, Any]]:
    """Post the training to a server on a cluster of ``nodes`` nodes: (wall from the post to
    the last job's end, the jobs' time summed, the training). ``lose_node``: kill the
    second node once a seed on it saved a checkpoint and went ``--lost-steps`` further, and
    put what that cost in the training's ``"lost"``. ``workers``: the server's jobs in
    flight; ``beside``: called just before the post (to start work beside the training)."""
    import httpx
    from backends import create_pg_database, drop_pg_database, fresh_database_name
    from ray_cluster import RayCluster
    from serving import Server, cli, server_env

    db_name = fresh_database_name("bench_cluster")
    url = create_pg_database(db_name)
    cluster = RayCluster()
    server = None
    try:
        cluster.start_head()
        for _ in range(nodes - 1):
            cluster.add_node()
        cluster.wait_alive(nodes)
        env = server_env(
            url,
            executor="ray",
            ray_address=cluster.address,
            workers=workers,
            checkpoint_steps=args.checkpoint_steps,
        )
        env["RAY_AUTH_TOKEN_PATH"] = cluster.env["RAY_AUTH_TOKEN_PATH"]
        cli(env, "db", "upgrade")
        token = json.loads(cli(env, "token", "create", "--scope", "write", "--json"))["token"]
        server = Server(env)
        server.start()
        # one connection for the whole phase (a client per request builds a TLS context
        # each time: tens of ms of CPU taken from the trainings)
        http = httpx.Client(
            base_url=f"{server.url}/api/v1",
            headers={"Authorization": f"Bearer {token}"},
            timeout=60,
        )
        cpu_before = by_kind()
        if beside is not None:
            beside()
        posted = time.time()
        answer = http.post("/trainings", json=_body(args, seeds, name))
        answer.raise_for_status()
        training_id = answer.json()["id"]
        lost = _lose_second_node(args, cluster, http, url, training_id) if lose_node else None
        while True:
            training = http.get(f"/trainings/{training_id}").json()
            # the last seed's job finishes just after the version it registered
            if training["status"] in ("succeeded", "failed", "cancelled") and all(
                r["job"]["finished_at"] for r in training["runs"]
            ):
                break
            time.sleep(args.poll)
        now = by_kind()
        training["cpu"] = cpu_spent(cpu_before, now)
        # each job's worker and each idle one
        training["niceness"] = sorted({p.nice for kind, p in now.values() if kind == JOBS})
        # from the post to the last job's end as the server recorded it (same clock), not to
        # the poll that saw it
        wall = max(_stamp(r["job"]["finished_at"]) for r in training["runs"]) - posted
        if training["status"] != "succeeded":
            raise RuntimeError(f"the training {training['status']}: {training['error']}")
        jobs = sum(_seconds(r["job"]) for r in training["runs"])
        if lost is not None:
            training["lost"] = lost
        http.close()
        return wall, jobs, training
    finally:
        if server is not None:
            server.stop()
        cluster.stop()
        drop_pg_database(db_name)


def _lose_second_node(
    args: argparse.Namespace, cluster: Any, http: Any, db_url: str, training_id: str
) -> dict[str, Any]:
    """Kill the second node (its processes, workers included) once a seed running on it saved
    a checkpoint and went ``args.lost_steps`` steps past it; the victim run's id, the step of
    its checkpoint and the steps it had done when the node went."""

    from skillbank.registry import Database, Registry
    from skillbank.registry.checkpoints import CheckpointStore

    second = cluster.node_ids()[cluster.nodes[1].port][0]
    checkpoints = CheckpointStore(Registry(Database(db_url)).blobs)
    deadline = time.monotonic() + 1800
    while time.monotonic() < deadline:
        runs = http.get(f"/trainings/{training_id}").json()["runs"]
        for run in runs:
            saved = checkpoints.latest(run["id"], "state") if run["node_id"] == second else None
            if saved is not None and run["steps_done"] >= saved.step + args.lost_steps:
                killed_at = time.time()
                cluster.kill(cluster.nodes[1])
                # what the lost worker had reported and saved when its node went
                after = http.get(f"/trainings/{training_id}")
                reported = next(r for r in after.json()["runs"] if r["id"] == run["id"])
                last = checkpoints.latest(run["id"], "state")
                return {
                    "run": run["id"],
                    "checkpoint": (last or saved).step,
                    "steps_at_kill": max(run["steps_done"], reported["steps_done"]),
                    "killed_at": killed_at,
                }
        time.sleep(0.2)
    raise RuntimeError("no seed on the second node went past a checkpoint")


def lost_node_cost(args: argparse.Namespace, seeds: list[int], two_wall: float | None) -> None:
    """The two-node training once more, its second node killed mid-seed: what that cost
    (against ``two_wall``, the median two-node wall without a loss, when the rounds ran)."""
    before = _load()
    wall, _, training = on_cluster(args, seeds, 2, "reach_green_lost", lose_node=True)
    lost = training["lost"]
    victim = next(r for r in training["runs"] if r["id"] == lost["run"])
    again = victim["history"][-1]
    restarted = _stamp(again["started_at"])
    # a lower bound: progress is reported about every second
    redone = lost["steps_at_kill"] - int(again.get("resumed_from") or 0)
    moved = again["node_id"] != victim["history"][0]["node_id"]
    print(
        f"two nodes, the second killed mid-seed: {wall:.1f} s ({before}); the victim seed had done "
        f"{lost['steps_at_kill']} steps, its checkpoint was at {lost['checkpoint']}; its attempt "
        f"{victim['attempts']} started on {'the head' if moved else 'the same node'} "
        f"{restarted - lost['killed_at']:.1f} s after the kill, resumed from step "
        f"{again.get('resumed_from')} ({redone} steps done again at least); its wait includes "
        "Ray finding the node gone and a wait for a free CPU"
    )
    if two_wall is not None:
        print(f"  the loss cost {wall - two_wall:+.1f} s of wall time against the rounds' median")


def _stamp(text: str) -> float:
    from datetime import datetime

    return datetime.fromisoformat(text).timestamp()


def _seconds(job: dict[str, Any]) -> float:
    return _stamp(job["finished_at"]) - _stamp(job["started_at"])


def validation(episodes: int) -> tuple[float, float, bool, int]:
    """The zoo's reach_green over ``episodes`` episodes on a two-node cluster and in one
    process: (cluster wall, one-process wall, outcomes identical, successes)."""
    from ray_cluster import RayCluster

    from skillbank.compose.package import skill_policy_bytes
    from skillbank.compose.validate_rollouts import fan_out, rollout_chunk
    from skillbank.skills.bundle import load_bundle

    policy = skill_policy_bytes(
        load_bundle(ROOT / "skillbank" / "zoo" / "skills" / "reach_green.zip")
    )
    seeds = list(range(episodes))
    start = time.perf_counter()
    local = rollout_chunk(policy, seeds, 8, 0)
    one = time.perf_counter() - start
    cluster = RayCluster()
    try:
        cluster.start_head()
        cluster.add_node()
        cluster.wait_alive(2)
        os.environ["RAY_AUTH_TOKEN_PATH"] = cluster.env["RAY_AUTH_TOKEN_PATH"]
        import ray

        ray.init(address=cluster.address, log_to_driver=False)
        try:
            start = time.perf_counter()
            spread = fan_out(policy, seeds, 2, "ray", 8, 0)
            two = time.perf_counter() - start
        finally:
            ray.shutdown()
    finally:
        cluster.stop()
    same = [(e.seed, e.satisfied, e.length) for e in local] == [
        (e.seed, e.satisfied, e.length) for e in spread
    ]
    return two, one, same, sum(e.satisfied for e in local)


def _load() -> str:
    return "load " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def side_by_side(
    args: argparse.Namespace, seeds: list[int], name: str
) -> tuple[float, float, dict[str, Any], float, float]:
    """The trainings as jobs, one at a time, on a one-node cluster of one CPU, and the same
    trainings in a plain process on the other CPU at the same time, so that both see the
    machine as it is then: (wall, jobs' time, the training, the plain trainings' time and
    CPU seconds)."""
    procs: list[subprocess.Popen[str]] = []
    wall, jobs, training = on_cluster(
        args, seeds, 1, name, workers=1, beside=lambda: procs.append(plain(args, seeds))
    )
    each, cpu = walls(procs[0])
    return wall, jobs, training, sum(each), cpu


@dataclass(frozen=True)
class Figure:
    """A figure of a round: the phases it needs, its value from the round's measures, and
    the words it is printed in (formatted with the value)."""

    needs: tuple[str, ...]
    of: Callable[[dict[str, float]], float]
    says: str


#: the figures of a round
FIGURES = {
    "speed-up": Figure(
        ("one", "two"), lambda g: g["one"] / g["two"], "speed-up two nodes / one node {:.2f}x"
    ),
    "share of the ceiling": Figure(
        ("ceiling", "two"),
        lambda g: g["ceiling"] / g["two"],
        "two nodes' share of the ceiling {:.0%}",
    ),
    "job overhead": Figure(
        ("ceiling", "two"),
        lambda g: g["two_jobs"] / g["plain"] - 1,
        "overhead of a training as a job {:+.1%}",
    ),
    "job overhead side by side": Figure(
        ("paired",),
        lambda g: g["paired_jobs"] / g["paired_plain"] - 1,
        "overhead of a training as a job, side by side {:+.1%}",
    ),
    "share of the ceiling's CPU use": Figure(
        ("ceiling", "two"),
        lambda g: (g["two_cpu"] / g["two"]) / (g["ceiling_cpu"] / g["ceiling"]),
        "two nodes' trainings' CPU per second against the ceiling's {:.0%}",
    ),
}


def _busy(cpu: float, wall: float, cpus: int = 2) -> str:
    """The share of ``cpus`` CPUs that ``cpu`` CPU seconds kept busy over ``wall``."""
    return f"{cpu / (wall * cpus):.0%}"


def one_round(
    args: argparse.Namespace, seeds: list[int], r: int, phases: list[str]
) -> dict[str, float]:
    """The ``phases`` (of ceiling, one, two, paired) in round ``r``'s order; the round's
    figures (those of :data:`FIGURES` the phases give), and its two-node wall as "two"."""
    order = phases[r % len(phases) :] + phases[: r % len(phases)]
    got: dict[str, float] = {}
    for phase in order:
        before = _load()
        if phase == "ceiling":
            wall, each, cpu = ceiling(args, seeds)
            got["ceiling"], got["plain"], got["ceiling_cpu"] = wall, sum(each), cpu
            print(
                f"  ceiling (two plain processes): {wall:.1f} s, trainings {sum(each):.1f} s, "
                f"{cpu:.1f} CPU s ({_busy(cpu, wall)} of the two CPUs)"
            )
        else:
            nodes = 2 if phase == "two" else 1
            name = f"reach_green_{phase}_{r}"
            if phase == "paired":
                wall, jobs, training, beside, beside_cpu = side_by_side(args, seeds, name)
                got["paired_jobs"], got["paired_plain"] = jobs, beside
                print(
                    f"  side by side (one node, one job at a time; a plain process beside it): "
                    f"jobs {jobs:.1f} s, plain trainings {beside:.1f} s "
                    f"({beside_cpu:.1f} CPU s)"
                )
            else:
                wall, jobs, training = on_cluster(args, seeds, nodes, name)
                got[phase], got[f"{phase}_jobs"] = wall, jobs
            ran_on = len({run["node_id"] for run in training["runs"]})
            saved = [run["result"].get("checkpoints_saved", 0) for run in training["runs"]]
            label = {"one": "one node", "two": "two nodes", "paired": "paired, one node"}[phase]
            print(
                f"  {label}: {wall:.1f} s (jobs {jobs:.1f} s, "
                f"on {ran_on} node(s), checkpoints per seed {saved})"
            )
            # claimed to its run's start on the Ray worker (the task's start, the jobs' code
            # loaded there unless the node's worker was warm), by job in claim order
            starts = sorted(
                (_stamp(run["job"]["started_at"]), _stamp(run["history"][0]["started_at"]))
                for run in training["runs"]
            )
            print(
                "    claimed to started, by job: "
                + ", ".join(f"{begun - claimed:.2f} s" for claimed, begun in starts)
            )
            cpu = training["cpu"]
            jobs_cpu = got[f"{phase}_cpu"] = cpu.get(JOBS, 0.0)
            print(
                f"    CPU s by process over {wall:.0f} s x {os.cpu_count()} CPUs: "
                + ", ".join(f"{kind} {seconds:.1f}" for kind, seconds in cpu.items())
            )
            print(
                f"    the jobs' CPU s: {jobs_cpu:.1f} ({_busy(jobs_cpu, wall, nodes)} of the "
                "nodes' CPUs); "
                f"the Ray workers' niceness: {training['niceness']}"
            )
        print(f"    ({before} before, {_load()} after)")
    figures = {
        key: figure.of(got) for key, figure in FIGURES.items() if set(figure.needs) <= set(phases)
    }
    print(f"  round {r + 1}: " + "; ".join(FIGURES[k].says.format(v) for k, v in figures.items()))
    if "two" in got:
        figures["two"] = got["two"]
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", type=int, default=6000, help="SAC steps per seed")
    parser.add_argument("--seeds", default="0,1,2,3", help="the seeds, comma-separated")
    parser.add_argument("--select-episodes", type=int, default=10, help="selection episodes")
    parser.add_argument("--checkpoint-steps", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=2, help="rounds of the phases")
    parser.add_argument(
        "--phases",
        default="ceiling,one,two,paired",
        help="the phases of a round, comma-separated (ceiling, one, two, paired; the speed-up "
        "needs one and two, the share of the ceiling and the job overhead ceiling and two, "
        "the job overhead side by side paired)",
    )
    parser.add_argument(
        "--poll", type=float, default=2.0, help="seconds between looks at a training"
    )
    parser.add_argument(
        "--episodes", type=int, default=200, help="robot validation episodes (0: none)"
    )
    parser.add_argument(
        "--worker-niceness",
        type=int,
        default=None,
        help="the niceness Ray starts its workers at (RAY_worker_niceness on every node; "
        "Ray's own default: 15)",
    )
    parser.add_argument(
        "--lose-node", action="store_true", help="then a two-node run that loses its second node"
    )
    parser.add_argument(
        "--lost-steps", type=int, default=500, help="steps past its checkpoint the victim runs"
    )
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    phases = [p for p in args.phases.split(",") if p]
    if not phases or set(phases) - {"ceiling", "one", "two", "paired"}:
        parser.error("--phases: ceiling, one, two and paired only")
    os.chdir(ROOT)  # the cluster's members import skillbank from this checkout
    if args.worker_niceness is not None:  # every node started hereafter reads it
        # Ray reads its settings as RAY_<name>, the name in its own case
        os.environ["RAY_worker_niceness"] = str(args.worker_niceness)  # noqa: SIM112

    rounds = []
    for r in range(args.rounds):
        print(f"round {r + 1} of {args.rounds}:")
        rounds.append(one_round(args, seeds, r, phases))
    if rounds:
        print(f"medians over {args.rounds} round(s):")
    for key in (k for k in FIGURES if rounds and k in rounds[0]):
        value = statistics.median(f[key] for f in rounds)
        each = ", ".join(f"{f[key]:.3f}" for f in rounds)
        print(f"  {FIGURES[key].says.format(value)} (rounds: {each})")
    if args.lose_node:
        two = statistics.median(f["two"] for f in rounds) if rounds and "two" in phases else None
        lost_node_cost(args, seeds, two)
    if args.episodes <= 0:
        return
    before = _load()
    cluster_s, one_s, same, successes = validation(args.episodes)
    print(
        f"validation of {args.episodes} episodes: cluster {cluster_s:.1f} s, one process "
        f"{one_s:.1f} s ({one_s / cluster_s:.2f}x); per-episode outcomes identical: {same}; "
        f"{successes}/{args.episodes} satisfied ({before} before)"
    )


if __name__ == "__main__":
    main()
