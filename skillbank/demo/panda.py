"""The panda-gym demo (``make demo WORLD=panda``): zoo skills on a world nobody here wrote.

No training: the zoo's four skills on ``panda/Reach-v3`` (panda-gym's ``PandaReach-v3`` with
three fixed targets ``A``, ``B``, ``C``) are registered with a loopback registry, composed
zero-shot through ``POST /api/v1/compositions`` (an AND and an OR of two reaches, the
three-reach AND, and the sequence ``F(near_a & F near_b)`` with the reach of ``C``), and every
skill and composition is validated on seeded episodes through ``POST /api/v1/validations``.

panda-gym starts every episode with the arm in one posture, so the registry's validations,
which start where the env does, roll out the same start each time. The demo therefore also runs
every policy from random starts (the end effector moved by inverse kinematics to a point drawn
in the workspace, :func:`skillbank.sim.panda.random_start`), locally on the downloaded
policies, and prints both tables. ``--retrain`` trains the panda zoo anew first
(``bench/train_panda.sh``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.stats import wilson_interval
from skillbank.demo.case import CaseStudy, run_case
from skillbank.errors import ConfigError, WorldError
from skillbank.runtime import load_policy
from skillbank.skills.bundle import load_bundle
from skillbank.worlds.env import WorldEnv
from skillbank.zoo import zoo_entry

WORLD = "panda/Reach-v3"
SKILLS = ("panda_reach_a", "panda_reach_b", "panda_reach_c", "panda_a_then_b")
PANDA = CaseStudy(
    world=WORLD,
    skills=dict.fromkeys(SKILLS),
    compositions=("panda_reach_a & panda_reach_b", "panda_reach_a | panda_reach_b"),
    methods=("max",),
    extra=(
        ("panda_reach_a & panda_reach_b & panda_reach_c", "max"),
        ("panda_a_then_b & panda_reach_c", "max"),
    ),
    # a validation makes its envs anew for every 10 seeds, and a panda-gym env takes a
    # tenth of a second or more to make: few envs cost less than batched inference saves
    validation_options={"n_envs": 4},
)
#: Minutes the panda zoo's training took on a 2-core machine shared with other work
#: (``bench/train_panda.sh``: 37 minutes at a load average of 4 to 10).
RETRAIN_MINUTES = 37
_TARGETS = {"A": "tab:red", "B": "tab:green", "C": "tab:blue"}
_REACH = 0.05


# ---- rollouts from random starts -----------------------------------------------------------


#: The demo's own envs, made once and reused by every policy (a panda-gym env takes seconds
#: to make: pybullet loads the arm and the table).
_ENVS: list[WorldEnv] = []


def _world_envs(n: int) -> list[WorldEnv]:
    """``n`` envs of the world from the demo's pool (made when first asked for)."""
    while len(_ENVS) < n:
        env = gym.make(WORLD).unwrapped
        if not isinstance(env, WorldEnv):
            raise WorldError(f"{WORLD} is not made by the world layer")
        _ENVS.append(env)
    return _ENVS[:n]


def close_envs() -> None:
    """Close the demo's envs."""
    while _ENVS:
        _ENVS.pop().close()


def _start(env: WorldEnv, seed: int) -> np.ndarray[Any, Any]:
    """The world's state after a seeded reset and a random start drawn from ``seed``."""
    from skillbank.sim.panda import random_start  # noqa: PLC0415 (imports panda-gym's world)

    env.reset(seed=seed)
    raw = random_start(env.inner, np.random.default_rng(np.random.SeedSequence([seed, 0x9A])))
    return np.asarray(env.layout.state(raw), dtype=np.float64)


def random_start_episodes(
    policy_zip: bytes, seeds: list[int], n_envs: int = 20
) -> list[tuple[bool, np.ndarray[Any, Any]]]:
    """(satisfied, state trajectory) of the policy from a random start per seed, ``n_envs``
    episodes in lockstep with batched inference; an episode ends when its automaton is
    terminal or at the world's episode length."""
    policy = load_policy(policy_zip)
    envs = _world_envs(min(n_envs, len(seeds)))
    out: list[tuple[bool, np.ndarray[Any, Any]]] = []
    for begin in range(0, len(seeds), len(envs)):
        wave = seeds[begin : begin + len(envs)]
        obs = np.stack([_start(env, s) for env, s in zip(envs, wave, strict=False)])
        policy.reset(obs)
        paths = [[row.copy()] for row in obs]
        for _ in range(envs[0].episode_steps):
            live = np.flatnonzero(~policy.terminal)
            if len(live) == 0:
                break
            actions = policy.act(obs)
            for i in live:
                obs[i] = envs[i].step(actions[i])[0]
                paths[i].append(obs[i].copy())
            policy.observe(obs)
        out += [(bool(ok), np.stack(p)) for ok, p in zip(policy.satisfied, paths, strict=True)]
    return out


def random_start_report(policy_zip: bytes, episodes: int) -> dict[str, Any]:
    """Success from ``episodes`` random starts (seeds 0 on), with its Wilson interval."""
    start = time.perf_counter()
    results = random_start_episodes(policy_zip, list(range(episodes)))
    k = sum(ok for ok, _ in results)
    interval = wilson_interval(k, len(results))
    return {
        "episodes": len(results),
        "successes": k,
        "success_rate": k / len(results),
        "ci_low": interval.low,
        "ci_high": interval.high,
        "mean_length": float(np.mean([len(p) - 1 for _, p in results])),
        "wall_time_s": time.perf_counter() - start,
    }


# ---- pictures --------------------------------------------------------------------------------


def save_paths_figure(policy_zip: bytes, title: str, path: Path, seeds: int = 4) -> None:
    """End-effector paths seen from above: the env's own start, then random starts."""
    # matplotlib is a dev extra, imported to draw
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    from matplotlib.patches import Circle  # noqa: PLC0415

    from skillbank.worlds import get_world  # noqa: PLC0415

    constants = dict(get_world(WORLD).definition.constants)
    episodes = random_start_episodes(policy_zip, list(range(seeds - 1)))
    fig, axes = plt.subplots(1, seeds, figsize=(3.0 * seeds, 3.2))
    for n, ax in enumerate(np.atleast_1d(axes)):
        if n == 0:
            ok, states = _own_start_episode(policy_zip)
            label = "panda-gym's start"
        else:
            ok, states = episodes[n - 1]
            label = f"random start {n - 1}"
        for name, colour in _TARGETS.items():
            x, y, z = constants[name]  # type: ignore[misc]
            ax.add_patch(Circle((x, y), _REACH, color=colour, alpha=0.5))
            ax.annotate(f"{name} (z {z:.2f})", (x, y), fontsize=6, ha="center")
        ax.scatter(states[:, 0], states[:, 1], c=np.arange(len(states)), cmap="viridis", s=6)
        ax.plot(states[:, 0], states[:, 1], linewidth=0.6, color="black", alpha=0.5)
        ax.set_title(
            f"{label}: {'satisfied' if ok else 'failed'} ({len(states) - 1} steps)", fontsize=7
        )
        ax.set_aspect("equal")
        ax.set_xlim(-0.25, 0.25)
        ax.set_ylim(-0.27, 0.27)
        ax.tick_params(labelsize=6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _own_start_episode(policy_zip: bytes) -> tuple[bool, np.ndarray[Any, Any]]:
    policy = load_policy(policy_zip)
    env = _world_envs(1)[0]
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    states = [obs]
    for _ in range(env.episode_steps):
        if policy.done:
            break
        obs = env.step(policy.act(obs))[0]
        states.append(obs)
    return bool(policy.satisfied[0]), np.stack(states)


# ---- the demo --------------------------------------------------------------------------------


def retrain() -> None:
    """Retrain the panda zoo (``bench/train_panda.sh``); needs a source checkout."""
    script = Path(__file__).resolve().parents[2] / "bench" / "train_panda.sh"
    if not script.exists():
        raise ConfigError(f"--retrain needs a source checkout ({script} is missing)")
    print(f"retraining the panda zoo with {script}: up to {RETRAIN_MINUTES} minutes on 2 cores")
    subprocess.run(["bash", str(script)], check=True)


def _policies(out: Path) -> dict[str, bytes]:
    """The demo's policies by task: each skill's own, then each downloaded composition."""
    policies = {n: skill_policy_bytes(load_bundle(zoo_entry(n).path), 1) for n in SKILLS}
    for formula, method in PANDA.submissions():
        slug = formula.replace(" ", "").replace("&", "_and_").replace("|", "_or_")
        policies[formula] = (out / f"policy_{slug}_{method}.zip").read_bytes()
    return policies


def _markdown_row(task: str, report: dict[str, Any]) -> str:
    ci = f"[{report['ci_low']:.3f}, {report['ci_high']:.3f}]"
    success = f"{report['successes']}/{report['episodes']} = {report['success_rate']:.3f}"
    return (
        f"| {task.replace('|', chr(92) + '|')} | {success} | {ci} | {report['mean_length']:.1f} |"
    )


def _draw(policy: bytes, title: str, path: Path) -> None:
    save_paths_figure(policy, title, path)


def run_panda(out_dir: str, episodes: int, retrain_zoo: bool = False) -> dict[str, Any]:
    """The panda demo; returns the details written to ``results.json``."""
    if retrain_zoo:
        retrain()
    start = time.perf_counter()
    out = Path(out_dir)
    threads = torch.get_num_threads()
    # the small networks' inference runs faster on one thread of 2 shared cores than on two
    torch.set_num_threads(1)
    try:
        details = run_case(PANDA, out, episodes, _draw)
        print(f"\n4. every policy from {episodes} random starts (local rollouts)", flush=True)
        details["random_starts"] = {}
        rows = []
        for task, policy in _policies(out).items():
            report = random_start_report(policy, episodes)
            details["random_starts"][task] = report
            rows.append(_markdown_row(task, report))
            print(f"  {rows[-1]}", flush=True)
    finally:
        close_envs()
        torch.set_num_threads(threads)
    table = "| task | success from random starts | 95% CI | mean steps |\n|---|---|---|---|\n"
    with (out / "results.md").open("a", encoding="utf-8") as fh:
        fh.write("\n" + table + "\n".join(rows) + "\n")
    details["demo_wall_time_s"] = time.perf_counter() - start
    (out / "results.json").write_text(json.dumps(details, indent=2, sort_keys=True, default=str))
    print(f"panda demo wall time {details['demo_wall_time_s']:.1f} s", file=sys.stdout)
    return details
