"""The rollouts of a validation: seeded episodes of a policy bundle in its world.

Episode ``i`` resets its world with its own seed, so a validation is reproducible; episodes run
in waves of parallel environments with batched policy inference, and end when the product
automaton is final or trapped or the world's episode ends. Each episode is summarised with the
robustness of its trajectory against the composed TLTL formula. :func:`rollout_chunk` is what
a worker process or Ray task runs; :func:`fan_out` spreads the seeds over them.
"""

from __future__ import annotations

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import skillbank.sim  # noqa: F401  (registers the worlds)
from skillbank.acceptance import Acceptance
from skillbank.runtime import ComposedPolicy, load_policy, policy_manifest
from skillbank.sim.models import world_horizon
from skillbank.spec import StateSignature, parse, robustness
from skillbank.worlds import get_world, make_world


@dataclass
class _Episode:
    states: list[NDArray[np.float64]]
    length: int = 0
    satisfied: bool = False
    terminal: bool = False
    automaton: tuple[int, ...] = ()


@dataclass(frozen=True)
class EpisodeSummary:
    """One validation episode: its seed, length, outcome, final automaton states, the
    robustness of its trajectory, and the trajectory itself when kept."""

    seed: int
    length: int
    satisfied: bool
    terminal: bool
    automaton: tuple[int, ...]
    robustness: float
    states: list[list[float]] | None = None


def _run_wave(
    policy: ComposedPolicy, envs: list[gym.Env[Any, Any]], seeds: list[int], horizon: int
) -> list[_Episode]:
    """One seeded episode in each env, in lockstep, with batched policy inference.

    An episode ends when its product automaton is terminal or its world ends it; its outcome
    is taken at that moment (later reads of a finished row change nothing recorded).
    """
    n = len(seeds)
    obs = np.stack([envs[i].reset(seed=seeds[i])[0] for i in range(n)]).astype(np.float64)
    policy.reset(obs)
    episodes = [_Episode(states=[obs[i].copy()]) for i in range(n)]
    done = np.zeros(n, dtype=bool)
    world_done = np.zeros(n, dtype=bool)
    for t in range(horizon + 1):
        terminal, satisfied, qs = policy.terminal, policy.satisfied, policy.automaton_states
        for i in np.flatnonzero(~done & (terminal | world_done | (t == horizon))):
            done[i] = True
            ep = episodes[i]
            ep.satisfied, ep.terminal = bool(satisfied[i]), bool(terminal[i])
            ep.automaton = tuple(int(q) for q in qs[i])
        if done.all():
            break
        actions = policy.act(obs)
        for i in np.flatnonzero(~done):
            nxt, _, terminated, truncated, _ = envs[i].step(actions[i])
            obs[i] = nxt
            episodes[i].states.append(obs[i].copy())
            episodes[i].length += 1
            world_done[i] = bool(terminated or truncated)
        policy.observe(obs)
    return episodes


def composed_formula(manifest: dict[str, Any]) -> str:
    """The TLTL text of a policy's task: the component specs under its acceptance."""
    specs = [str(c["fspa"]["spec"]) for c in manifest["components"]]
    return Acceptance.from_json(manifest["acceptance"]).format(lambda i: f"({specs[i]})")


def rollout_chunk(
    policy_zip: bytes, seeds: list[int], n_envs: int, keep: int
) -> list[EpisodeSummary]:
    """Roll out the episodes of ``seeds`` (a process or Ray task runs this on its own)."""
    world = get_world(str(policy_manifest(policy_zip)["world_id"]))
    policy = load_policy(policy_zip, labels=world.label_function())
    manifest = policy.manifest
    signature = StateSignature.from_dict(manifest["signature"])
    formula = parse(composed_formula(manifest), signature)
    envs: list[gym.Env[Any, Any]] = [
        make_world(manifest["world_id"]) for _ in range(min(n_envs, len(seeds)))
    ]
    try:
        horizon = world_horizon(envs[0])
        out: list[EpisodeSummary] = []
        for start in range(0, len(seeds), len(envs)):
            wave = seeds[start : start + len(envs)]
            for seed, ep in zip(
                wave, _run_wave(policy, envs[: len(wave)], wave, horizon), strict=True
            ):
                traj = np.stack(ep.states)
                rho = float(robustness(formula, signature, traj))
                kept = traj.tolist() if len(out) < keep else None
                out.append(
                    EpisodeSummary(
                        seed, ep.length, ep.satisfied, ep.terminal, ep.automaton, rho, kept
                    )
                )
        return out
    finally:
        for env in envs:
            env.close()


def _chunks(seeds: list[int], k: int) -> list[list[int]]:
    size = math.ceil(len(seeds) / k)
    return [seeds[i : i + size] for i in range(0, len(seeds), size)]


def fan_out(
    policy_zip: bytes, seeds: list[int], workers: int, executor: str, n_envs: int, keep: int
) -> list[EpisodeSummary]:
    """:func:`rollout_chunk` over ``workers`` processes (``"local"``) or Ray tasks (``"ray"``),
    one chunk of the seeds each, the summaries in the order of the seeds."""
    chunks = _chunks(seeds, workers)
    if executor == "ray":
        import ray  # noqa: PLC0415 (an optional extra, imported when asked for)

        if not ray.is_initialized():
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        task = ray.remote(rollout_chunk)
        refs = [task.remote(policy_zip, c, n_envs, keep) for c in chunks]
        return [ep for part in ray.get(refs) for ep in part]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=len(chunks), mp_context=context) as pool:
        futures = [pool.submit(rollout_chunk, policy_zip, c, n_envs, keep) for c in chunks]
        return [ep for f in futures for ep in f.result()]
