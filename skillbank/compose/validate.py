"""Validation of a skill or composed policy in simulation: success rate with its uncertainty.

Episodes start from seeded resets (episode ``i`` resets its world with ``seed + i``, so a
validation is reproducible), run in waves of parallel environments with batched policy
inference, and end when the product automaton is final or trapped or the world's episode ends.
The report gives the success rate with a 95% interval, episode lengths, the robustness of every
trajectory against the composed TLTL formula, where failures ended (automaton states, traps),
a few kept trajectories, and, on a world with a known model, the exact success probability.
An optional sequential test (SPRT) stops as soon as the result against a threshold is decided.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import skillbank.sim  # noqa: F401  (registers the worlds)
from skillbank.acceptance import Acceptance
from skillbank.automata.product import ProductFSPA
from skillbank.compose.stats import SPRT, clopper_pearson_interval, wilson_interval
from skillbank.errors import ConfigError, WorldError
from skillbank.runtime import ComposedPolicy, load_policy

logger = logging.getLogger(__name__)
ProgressFn = Callable[[float, str], None]
INTERVALS = ("wilson", "clopper-pearson")


@dataclass(frozen=True)
class ValidationOptions:
    """:param episodes: number of episodes (the most, with ``sprt``).
    :param seed: episode ``i`` resets with ``seed + i``.
    :param threshold: minimum success rate; ``passed`` compares the interval's lower bound.
    :param sprt: stop early once Wald's test decides against ``threshold``.
    :param n_envs: environments stepped together (one wave).
    """

    episodes: int = 200
    seed: int = 0
    threshold: float | None = None
    sprt: bool = False
    n_envs: int = 8
    keep_trajectories: int = 2
    interval: str = "wilson"
    exact: bool = True
    workers: int = 1
    executor: str = "local"

    def __post_init__(self) -> None:
        if not 1 <= self.episodes <= 1_000_000:
            raise ConfigError(f"episodes must lie in [1, 1000000], got {self.episodes}")
        if self.threshold is not None and not (
            math.isfinite(self.threshold) and 0.0 <= self.threshold <= 1.0
        ):
            raise ConfigError(f"threshold must lie in [0, 1], got {self.threshold}")
        if self.sprt and self.threshold is None:
            raise ConfigError("a sequential test needs a threshold")
        if not 1 <= self.n_envs <= 256:
            raise ConfigError(f"n_envs must lie in [1, 256], got {self.n_envs}")
        if not 1 <= self.workers <= 64 or self.executor not in ("local", "ray"):
            raise ConfigError("workers must lie in [1, 64] and executor be 'local' or 'ray'")
        if self.interval not in INTERVALS:
            raise ConfigError(f"unknown interval {self.interval!r} (use one of {INTERVALS})")

    @staticmethod
    def from_dict(data: dict[str, Any] | None) -> ValidationOptions:
        data = dict(data or {})
        known = {f for f in ValidationOptions.__dataclass_fields__}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown validation option(s) {unknown}; known: {sorted(known)}")
        return ValidationOptions(**data)


@dataclass(frozen=True)
class ValidationReport:
    world_id: str
    formula: str
    episodes: int
    successes: int
    success_rate: float
    ci_low: float
    ci_high: float
    interval: str
    threshold: float | None
    passed: bool | None
    sprt_decision: str | None
    mean_length: float
    max_length: int
    robustness_mean: float | None
    failures: dict[str, int]
    traps: int
    exact_success: float | None
    wall_time_s: float
    trajectories: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _world_horizon(env: gym.Env[Any, Any]) -> int:
    spec = env.spec
    steps = spec.max_episode_steps if spec is not None else None
    for name in ("horizon", "episode_steps"):
        value = getattr(env.unwrapped, name, None)
        if isinstance(value, int):
            return value
    return int(steps or 1000)


@dataclass
class _Episode:
    states: list[NDArray[np.float64]]
    length: int = 0
    satisfied: bool = False
    terminal: bool = False
    automaton: tuple[int, ...] = ()


def world_model(world_id: str) -> tuple[Any, int]:
    """A world's exact model (None when it has none) and its episode horizon."""
    env = gym.make(world_id)
    try:
        model_fn = getattr(env.unwrapped, "exact_model", None)
        return (None if model_fn is None else model_fn()), _world_horizon(env)
    finally:
        env.close()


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


@dataclass(frozen=True)
class EpisodeSummary:
    seed: int
    length: int
    satisfied: bool
    terminal: bool
    automaton: tuple[int, ...]
    robustness: float
    states: list[list[float]] | None = None


def rollout_chunk(
    policy_zip: bytes, seeds: list[int], n_envs: int, keep: int
) -> list[EpisodeSummary]:
    """Roll out the episodes of ``seeds`` (a process or Ray task runs this on its own)."""
    from skillbank.spec import StateSignature, parse, robustness

    policy = load_policy(policy_zip)
    manifest = policy.manifest
    signature = StateSignature.from_dict(manifest["signature"])
    formula = parse(composed_formula(manifest), signature)
    envs = [gym.make(manifest["world_id"]) for _ in range(min(n_envs, len(seeds)))]
    try:
        horizon = _world_horizon(envs[0])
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


def _check_world(manifest: dict[str, Any], world_id: str | None) -> str:
    from skillbank.sim import resolve_world_id, world_signature

    wid = str(manifest["world_id"])
    if world_id is not None and resolve_world_id(world_id) != resolve_world_id(wid):
        raise WorldError(f"the policy is for {wid}, not for {world_id}")
    if world_signature(wid).to_dict() != manifest["signature"]:
        raise WorldError(f"the policy's state signature does not match the world {wid}")
    return wid


def policy_product(manifest: dict[str, Any]) -> ProductFSPA:
    """The (eager) product automaton of a policy bundle's components, with the library."""
    from skillbank.automata import FSPA
    from skillbank.automata.product import product
    from skillbank.spec import StateSignature

    signature = StateSignature.from_dict(manifest["signature"])
    fspas = [FSPA.from_json(c["fspa"], signature=signature) for c in manifest["components"]]
    return product(fspas, Acceptance.from_json(manifest["acceptance"]))


def exact_success(policy: ComposedPolicy) -> float | None:
    """Exact success probability of a greedy policy on a world with a model (else None)."""
    from skillbank.skills.exact import augment, success_probability

    if policy.policy_type != "greedy":
        return None
    manifest = policy.manifest
    model, horizon = world_model(manifest["world_id"])
    if model is None:
        return None
    prod = policy_product(manifest)
    aug = augment(model, prod)
    table = greedy_table(policy, prod, aug.cell_obs, aug.n_q)
    return min(1.0, max(0.0, success_probability(table, aug, horizon)))


def greedy_table(
    policy: ComposedPolicy, prod: ProductFSPA, cell_obs: NDArray[Any], n_q: int | None = None
) -> NDArray[np.int64]:
    """A greedy policy's action in every (cell, product state); terminal states get 0."""
    cells = np.asarray(cell_obs, dtype=np.float64)
    table = np.zeros((len(cells), prod.n_states if n_q is None else n_q), dtype=np.int64)
    for q in prod.non_terminal_states():
        tuples = np.tile(np.array(prod.component_states(q)), (len(cells), 1))
        table[:, q] = np.argmax(policy.q_values(cells, tuples), axis=1)
    return table


def _chunks(seeds: list[int], k: int) -> list[list[int]]:
    size = math.ceil(len(seeds) / k)
    return [seeds[i : i + size] for i in range(0, len(seeds), size)]


def _fan_out(
    policy_zip: bytes, seeds: list[int], options: ValidationOptions
) -> list[EpisodeSummary]:
    chunks = _chunks(seeds, options.workers)
    keep = options.keep_trajectories
    if options.executor == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(num_cpus=options.workers, include_dashboard=False, log_to_driver=False)
        task = ray.remote(rollout_chunk)
        refs = [task.remote(policy_zip, c, options.n_envs, keep) for c in chunks]
        return [ep for part in ray.get(refs) for ep in part]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=len(chunks), mp_context=context) as pool:
        futures = [pool.submit(rollout_chunk, policy_zip, c, options.n_envs, keep) for c in chunks]
        return [ep for f in futures for ep in f.result()]


def validate_policy(
    policy: bytes | str | Path,
    options: ValidationOptions,
    world_id: str | None = None,
    progress: ProgressFn | None = None,
) -> ValidationReport:
    """Validate a policy bundle (bytes or path) in its world; see the module docstring."""
    start = time.perf_counter()
    policy_zip = policy if isinstance(policy, bytes) else Path(policy).read_bytes()
    loaded = load_policy(policy_zip)
    wid = _check_world(loaded.manifest, world_id)
    seeds = [options.seed + i for i in range(options.episodes)]
    episodes: list[EpisodeSummary] = []
    decision: str | None = None
    test = SPRT(options.threshold) if options.sprt and options.threshold is not None else None
    if test is None and (options.workers > 1 or options.executor == "ray"):
        episodes = _fan_out(policy_zip, seeds, options)
    else:
        step = max(options.n_envs, 10)
        for begin in range(0, len(seeds), step):
            keep = max(0, options.keep_trajectories - len(episodes))
            episodes += rollout_chunk(policy_zip, seeds[begin : begin + step], options.n_envs, keep)
            if progress is not None:
                progress(len(episodes) / len(seeds), f"{len(episodes)}/{len(seeds)} episodes")
            if test is not None:
                decision = test.decide(sum(e.satisfied for e in episodes), len(episodes))
                if decision != "continue":
                    break
    return _report(loaded, wid, episodes, options, decision, time.perf_counter() - start)


def _report(
    policy: ComposedPolicy,
    world_id: str,
    episodes: list[EpisodeSummary],
    options: ValidationOptions,
    decision: str | None,
    wall: float,
) -> ValidationReport:
    n = len(episodes)
    k = sum(e.satisfied for e in episodes)
    ci = (wilson_interval if options.interval == "wilson" else clopper_pearson_interval)(k, n)
    passed: bool | None = None
    if options.threshold is not None:
        if decision in ("accept", "reject"):
            passed = decision == "accept"
        else:
            passed = ci.low >= options.threshold
    failed = [e for e in episodes if not e.satisfied]
    rhos = [e.robustness for e in episodes if math.isfinite(e.robustness)]
    kept = [
        {
            "seed": e.seed,
            "satisfied": e.satisfied,
            "automaton": list(e.automaton),
            "states": e.states,
        }
        for e in episodes
        if e.states is not None
    ]
    return ValidationReport(
        world_id=world_id,
        formula=composed_formula(policy.manifest),
        episodes=n,
        successes=k,
        success_rate=k / n,
        ci_low=ci.low,
        ci_high=ci.high,
        interval=options.interval,
        threshold=options.threshold,
        passed=passed,
        sprt_decision=decision,
        mean_length=float(np.mean([e.length for e in episodes])),
        max_length=max(e.length for e in episodes),
        robustness_mean=float(np.mean(rhos)) if rhos else None,
        failures=dict(Counter(str(list(e.automaton)) for e in failed)),
        traps=sum(e.terminal for e in failed),
        exact_success=exact_success(policy) if options.exact else None,
        wall_time_s=wall,
        trajectories=kept,
    )
