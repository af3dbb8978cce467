"""A trained skill as a value, its conversion to and from a bundle, and ``train_skill``.

A :class:`TrainedSkill` holds everything the registry stores and composition reuses: the spec and
its FSPA, the world and its signature, the critic (and actor), the replay arrays, the training
config and record. :func:`to_bundle` / :func:`skill_from_bundle` convert it losslessly to the
bundle format (safetensors + manifest); nothing of the trainer (SB3) is kept.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from pydantic import ValidationError

from skillbank.automata import FSPA, to_fspa
from skillbank.errors import (
    ArtifactError,
    ConfigError,
    SkillbankError,
    WorldError,
    validation_problems,
)
from skillbank.layout import ObservationLayout
from skillbank.sim import get_world
from skillbank.sim.fspa_env import parse_for_world
from skillbank.skills.actors import Actor, actor_from_arrays
from skillbank.skills.bundle import (
    ACTOR_FILE,
    CRITIC_FILE,
    MANIFEST_FILE,
    REPLAY_FILE,
    BundleManifest,
    SkillBundle,
)
from skillbank.skills.checkpoint import Checkpointer
from skillbank.skills.config import (
    DDPGConfig,
    DQNConfig,
    SACConfig,
    TabularQConfig,
    TD3Config,
    TrainingConfig,
    ValueIterationConfig,
    config_from_dict,
)
from skillbank.skills.critics import Critic, TabularCritic, critic_from_arrays
from skillbank.skills.exact import augment, greedy_policy, success_probability, value_iteration
from skillbank.skills.record import ProgressHook, Replay, TrainingProgress, TrainingRecord
from skillbank.skills.shaped import shaped_critic
from skillbank.skills.spaces import space_to_dict
from skillbank.skills.tabular import evaluate_policy, q_learning, sample_next_cells
from skillbank.skills.world_record import (
    WorldRecord,
    assumed_record,
    record_of,
    world_record,
)
from skillbank.spec import StateSignature

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class TrainedSkill:
    """A policy and critic for one TLTL spec on one world.

    ``observation_space`` and ``action_space`` are the *world's* spaces as bundle dicts: the
    critic and actor read the world observation and the FSPA state separately.

    The world's record (bundle schema 2): ``world_fingerprint`` (empty: not recorded; the
    bundle then takes this process's world's), the ``world_identity`` it hashes, the
    ``world_package_versions`` and the ``observation_layout``; ``lineage`` and ``card``
    (``description``, ``license``, ``citation``) are carried from bundle to bundle.
    """

    spec: str
    world_id: str
    signature: Any
    fspa: Any
    critic: Critic
    actor: Actor | None
    replay: Replay
    config: TrainingConfig
    record: TrainingRecord
    observation_space: dict[str, Any]
    action_space: dict[str, Any]
    world_fingerprint: str = ""
    world_package_versions: Mapping[str, str] = field(default_factory=dict)
    observation_layout: ObservationLayout | None = None
    world_identity: Mapping[str, Any] | None = None
    lineage: Mapping[str, Any] | None = None
    card: Mapping[str, str] = field(default_factory=dict)

    @property
    def algorithm(self) -> str:
        """The training algorithm's name (``q_learning``, ``sac``, ...)."""
        return self.config.algorithm

    @property
    def discount(self) -> float:
        """The discount ``gamma`` the critic was trained with."""
        return float(self.config.discount)

    @property
    def reward_mode(self) -> str:
        """The reward the critic was trained on (``indicator`` or ``dense``)."""
        return str(self.config.reward_mode)


def _record_to_write(skill: TrainedSkill) -> WorldRecord:
    """The skill's world record, completed from this process's world where the skill lacks
    one (a skill built by hand): a new bundle always records its world."""
    if skill.world_fingerprint:
        record = WorldRecord(
            skill.world_fingerprint,
            skill.world_identity,
            skill.world_package_versions,
            skill.observation_layout,
        )
    else:
        record = world_record(skill.world_id, skill.observation_layout)
    if record.layout is None:
        record = dataclasses.replace(record, layout=get_world(skill.world_id).layout)
    return record


def to_bundle(skill: TrainedSkill, name: str, version_label: str = "") -> Any:
    """The skill as a :class:`~skillbank.skills.bundle.SkillBundle` (manifest + tensors),
    its manifest of schema version 2 with the world's record (:func:`_record_to_write`)."""

    world = _record_to_write(skill)
    try:
        manifest = BundleManifest(
            name=name,
            version_label=version_label,
            spec=skill.spec,
            world_id=skill.world_id,
            signature=skill.signature.to_dict(),
            fspa=skill.fspa.to_json(),
            observation_space=skill.observation_space,
            action_space=skill.action_space,
            algorithm=skill.algorithm,
            config=skill.config.to_dict(),
            discount=skill.discount,
            reward_mode=skill.reward_mode,
            critic={"kind": skill.critic.kind, "arch": skill.critic.arch()},
            actor=None
            if skill.actor is None
            else {"kind": skill.actor.kind, "arch": skill.actor.arch()},
            training_record=skill.record.to_dict(),
            world_fingerprint=world.fingerprint,
            world_identity=None if world.identity is None else dict(world.identity),
            world_package_versions=dict(world.package_versions),
            observation_layout=None if world.layout is None else world.layout.to_json(),
            lineage=None if skill.lineage is None else dict(skill.lineage),
            **dict(skill.card),
        )
    except ValidationError as exc:
        problems = validation_problems(exc)
        raise ArtifactError(f"the skill does not fit a bundle manifest: {problems}") from None
    actor = None if skill.actor is None else skill.actor.state_dict()
    return SkillBundle(manifest, skill.critic.state_dict(), actor, skill.replay.to_arrays(), None)


def skill_from_bundle(bundle: Any) -> TrainedSkill:
    """Rebuild a skill from a loaded bundle; ArtifactError when its parts disagree.

    This is how everything after registration reads a skill (compositions, validations,
    policies), and what registration checks a bundle with. Each refusal names the bundle's
    file it is about (``details["file"]``).
    """
    m = bundle.manifest
    with _reading(m.name, MANIFEST_FILE):
        signature = StateSignature.from_dict(m.signature)
        fspa = FSPA.from_json(m.fspa, signature=signature)
        config = config_from_dict(dict(m.config))
        record = TrainingRecord.from_dict(m.training_record)
    with _reading(m.name, CRITIC_FILE):
        critic = critic_from_arrays(m.critic.kind, m.critic.arch, bundle.critic)
        _check_consistent(critic, fspa, signature)
        critic = shaped_critic(critic, fspa, config)
    actor = None
    if m.actor is not None:
        with _reading(m.name, ACTOR_FILE):
            if bundle.actor is None:
                raise ArtifactError("the manifest names an actor but the bundle holds none")
            actor = actor_from_arrays(m.actor.kind, m.actor.arch, bundle.actor)
    with _reading(m.name, REPLAY_FILE):
        replay = Replay.from_arrays(bundle.replay)
        if replay.obs.ndim != 2 or replay.obs.shape[1] != signature.dim:
            raise ArtifactError(
                f"observations of shape {list(replay.obs.shape)[1:]}, the signature "
                f"describes {signature.dim} values"
            )
    return TrainedSkill(
        spec=m.spec,
        world_id=m.world_id,
        signature=signature,
        fspa=fspa,
        critic=critic,
        actor=actor,
        replay=replay,
        config=config,
        record=record,
        observation_space=dict(m.observation_space),
        action_space=dict(m.action_space),
        **_world_fields(m),
    )


def _world_fields(m: BundleManifest) -> dict[str, Any]:
    """The skill's fields of its world record, lineage and card, from its manifest: a
    manifest that records no world (schema 1) gets the built-in world's, where this process
    has it."""
    record: WorldRecord | None = WorldRecord(
        m.world_fingerprint, m.world_identity, m.world_package_versions
    )
    if not m.records_world:
        record = assumed_record(m.world_id)
    card = {"description": m.description, "license": m.license, "citation": m.citation}
    return {
        "world_fingerprint": record.fingerprint if record else "",
        "world_package_versions": dict(record.package_versions) if record else {},
        "world_identity": record.identity if record else None,
        "observation_layout": m.layout(),
        "lineage": None if m.lineage is None else m.lineage.model_dump(mode="json"),
        "card": {k: v for k, v in card.items() if v},
    }


@contextmanager
def _reading(name: str, filename: str) -> Iterator[None]:
    """Refusals while reading ``filename`` of bundle ``name``, as ArtifactErrors naming both."""
    try:
        yield
    except SkillbankError as exc:
        details = {**exc.details, "file": filename}
        raise ArtifactError(f"bundle {name!r}, {filename}: {exc.message}", **details) from exc


def _check_consistent(critic: Critic, fspa: Any, signature: Any) -> None:
    arch = critic.arch()
    if int(arch["n_fspa_states"]) != int(fspa.encoding_dim):
        raise ArtifactError(
            f"the critic reads {arch['n_fspa_states']} automaton states, "
            f"the FSPA has {fspa.encoding_dim}"
        )
    obs_dim = 2 if isinstance(critic, TabularCritic) else int(arch["obs_dim"])
    if obs_dim != int(signature.dim):
        raise ArtifactError(
            f"the critic reads {obs_dim} observation values, "
            f"the signature describes {signature.dim}"
        )


def build_fspa(world_id: str, spec_text: str) -> tuple[str, Any, Any]:
    """(registered world id, signature, FSPA) of a spec on a world, with the world's errors."""
    world = get_world(world_id)
    signature = world.signature
    return world.id, signature, to_fspa(parse_for_world(world.id, spec_text, signature), signature)


def world_spaces(world_id: str) -> tuple[dict[str, Any], dict[str, Any], gym.Env[Any, Any]]:
    """A world's observation and action spaces as JSON, and the environment made to read them."""
    env = get_world(world_id).make()
    return space_to_dict(env.observation_space), space_to_dict(env.action_space), env


def train_skill(
    world_id: str,
    spec_text: str,
    config: TrainingConfig,
    progress: ProgressHook | None = None,
    show_progress_bar: bool = False,
    checkpoints: Checkpointer | None = None,
) -> TrainedSkill:
    """Train a skill for ``spec_text`` on ``world_id``, dispatching on the config's type.

    Tabular Q-learning and value iteration need a world with an exact model (the grid world);
    DQN needs discrete actions; SAC/TD3/DDPG continuous ones. ``progress`` is called as the
    trainer goes (:data:`~skillbank.skills.record.ProgressHook`) and a last time with the
    evaluated success rate of the run's record; what it raises stops the training.
    ``checkpoints`` saves and resumes the trainer's state where the trainer supports it
    (tabular Q-learning, DQN, SAC, TD3, DDPG); value iteration starts afresh and saves none.
    """
    wid, signature, fspa = build_fspa(world_id, spec_text)
    obs_space, act_space, env = world_spaces(wid)
    world = record_of(get_world(wid), getattr(env.unwrapped, "layout", None))
    try:
        if isinstance(config, TabularQConfig | ValueIterationConfig):
            critic, replay, record = _train_exact_model(env, fspa, config, progress, checkpoints)
            actor: Actor | None = None
        elif isinstance(config, DQNConfig | SACConfig | TD3Config | DDPGConfig):
            # SB3 loads when training starts
            from skillbank.skills.sb3 import train_sb3  # noqa: PLC0415

            out = train_sb3(wid, fspa, config, progress, show_progress_bar, checkpoints)
            critic, actor, replay, record = out.critic, out.actor, out.replay, out.record
        else:
            raise ConfigError(f"no trainer for config type {type(config).__name__}")
    finally:
        env.close()
    if progress is not None:
        progress(
            TrainingProgress(
                record.budget, config.steps, record.eval_mean_return, record.eval_success_rate
            )
        )
    return TrainedSkill(
        spec_text,
        wid,
        signature,
        fspa,
        critic,
        actor,
        replay,
        config,
        record,
        obs_space,
        act_space,
        world_fingerprint=world.fingerprint,
        world_package_versions=world.package_versions,
        observation_layout=world.layout,
        world_identity=world.identity,
    )


def _train_exact_model(
    env: gym.Env[Any, Any],
    fspa: Any,
    config: TabularQConfig | ValueIterationConfig,
    progress: ProgressHook | None,
    checkpoints: Checkpointer | None = None,
) -> tuple[Critic, Replay, TrainingRecord]:
    exact_model = getattr(env.unwrapped, "exact_model", None)
    if exact_model is None:
        raise WorldError(f"{config.algorithm} needs a world with an exact model (the grid world)")
    model = exact_model()
    aug = augment(model, fspa, config.reward_mode, config.step_penalty)
    if isinstance(config, TabularQConfig):
        out = q_learning(aug, config, model.width, model.height, progress, checkpoints=checkpoints)
        return out.critic, out.replay, out.record
    return _solve(aug, config, model.width, model.height)


def _solve(
    aug: Any, config: ValueIterationConfig, width: int, height: int
) -> tuple[Critic, Replay, TrainingRecord]:
    """Value iteration as a "trainer": the exact table, one transition per (s, q, a)."""

    start = time.perf_counter()
    vi = value_iteration(aug, config.discount, config.tol, config.max_iterations)
    rng = np.random.default_rng(config.seed)
    s, q, a = (g.ravel() for g in np.meshgrid(*map(np.arange, vi.q_table.shape), indexing="ij"))
    s2 = sample_next_cells(np.cumsum(aug.P, axis=2), s, a, rng)
    q2 = aug.next_q[q, s2]
    replay = Replay(
        aug.cell_obs[s],
        a.astype(np.int64),
        aug.reward[q, s2].astype(np.float32),
        aug.cell_obs[s2],
        aug.stops[q, s2],  # terminal automaton states and the model's end cells
        q.astype(np.int64),
        q2.astype(np.int64),
    )
    policy = greedy_policy(vi.q_table)
    rate, mean_ret = evaluate_policy(aug, policy, config.eval_episodes, config.horizon, rng)
    record = TrainingRecord(
        algorithm=config.algorithm,
        budget=vi.iterations,
        wall_time_s=time.perf_counter() - start,
        eval_episodes=config.eval_episodes,
        eval_success_rate=rate,
        eval_mean_return=mean_ret,
        metrics={
            "exact_success_probability": success_probability(policy, aug, config.horizon),
            "residual": vi.residual,
        },
    )
    critic = TabularCritic(vi.q_table.astype(np.float32), width, height, "y_major")
    return critic, replay, record
