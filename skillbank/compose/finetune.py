"""Fine-tuning a composition into a new skill of the composition's own spec.

A composition answers a new task with no new exploration, but it cannot beat its components
by much. A short training on the composition's own task, started from what the composition
already knows, makes it a skill like any other: stored with its spec's own (minimal) FSPA and
composed again.

The composition's task is the TLTL spec its acceptance stands for (:func:`composition_spec`:
the operands' specs combined by the query's ``&`` and ``|``). The product automaton and that
spec's FSPA accept the same language but number (and encode) their states differently: the
product of ``traverse & interrupt`` has 14 reachable states in an 8-value encoding, the spec's
own automaton fewer, one-hot. Each product state is mapped to the spec state with the same
residual language (:func:`skillbank.automata.residual.state_map`, which refuses automata whose
languages differ), and every input is re-encoded.

What the new skill starts from (:class:`WarmStart`, each part can be switched off to measure
what it brings):

* **actor**: the zero-shot choice distilled into the learner's actor: the composed policy's
  actions (GPI over the components' actors, :mod:`skillbank.compose.gpi`) regressed at
  observations from the components' replay buffers, each paired with a non-terminal spec
  state read through a product state of the same residual; the exploration noise starts small
  (``log_std``) so that the first episodes act as the composition does;
* **critic**: the learner's critics regressed on the composed critic ``Q(s, a, p)`` at the same
  pairs, with the composition's actions and uniform ones (less the spec's shaping potential
  where the trainer shapes its reward, since the learner's critic is the shaped one), copied
  into the target critics;
* **replay**: the components' stored transitions relabelled for the spec: every world step read
  from every non-terminal spec state, with the trainer's own reward (bonus, penalties and
  shaping), so that learning starts on data instead of on nothing.

On a world with an exact model (the grid) the learner is tabular Q-learning and its table
starts from the composed critic read the same way (``critic``); actors and replay do not apply.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from numpy.typing import NDArray

from skillbank.automata.language import language_of
from skillbank.automata.product import ProductFSPA, product
from skillbank.automata.residual import product_language, state_map
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.finetune_state import plain, skill_bytes, skill_of
from skillbank.compose.gpi import GPIPolicy
from skillbank.compose.query import Query, QueryAnd, QueryNode, SkillRef
from skillbank.compose.service import CompositionOptions, Operand, check_compatible
from skillbank.errors import ArtifactError, ConfigError
from skillbank.runtime.gpi import GPIConfig
from skillbank.sim import get_world
from skillbank.skills.checkpoint import Checkpointer, TrainerState
from skillbank.skills.config import SACConfig, TabularQConfig, TrainingConfig
from skillbank.skills.record import (
    ProgressHook,
    Replay,
    TrainingProgress,
    TrainingRecord,
    summarise_curve,
)
from skillbank.skills.skill import TrainedSkill, build_fspa, skill_from_bundle
from skillbank.skills.world_record import record_of

if TYPE_CHECKING:
    from skillbank.skills.sb3_checkpoint import Extra

logger = logging.getLogger(__name__)

__all__ = ["FineTuneOutcome", "WarmStart", "composition_spec", "finetune"]

#: Called with the environment steps done and the skill as it stands then.
CheckpointFn = Callable[[int, TrainedSkill], None]


@dataclass(frozen=True)
class WarmStart:
    """What fine-tuning starts from (see the module docstring).

    :param actor: distil the composed policy into the actor.
    :param critic: regress the critics (the tabular table) on the composed critic.
    :param replay: the components' replay, relabelled for the spec, in the learner's buffer.
    :param behaviour_steps: environment steps (of the budget) acted by the composed policy
        first; their transitions go into the learner's buffer and their states, labelled with
        the composed policy's actions, into the actor's fit (continuous learners).
    :param pairs: (observation, spec state) pairs from the replay the fits use.
    :param updates: gradient steps of each fit.
    :param critic_updates: the learner's own updates of its critics, the actor held, on the
        buffer before learning goes on (no environment step).
    :param freeze_fraction: share of the remaining budget over which the actor is held while
        the critics learn from the new data (continuous learners).
    :param anchor: weight of the pull of the actor's mean towards the warm-started actor's
        (squared distance of the squashed means), falling linearly to 0 over
        ``anchor_fraction`` of the budget; 0 for none.
    :param log_std: the distilled actor's log standard deviation (before squashing).
    """

    actor: bool = True
    critic: bool = True
    replay: bool = True
    behaviour_steps: int = 2_000
    pairs: int = 16_384
    updates: int = 3_000
    critic_updates: int = 2_000
    freeze_fraction: float = 0.3
    anchor: float = 10.0
    anchor_fraction: float = 0.5
    batch_size: int = 256
    learning_rate: float = 1e-3
    log_std: float = -1.5

    def __post_init__(self) -> None:
        counts = (self.behaviour_steps, self.updates, self.critic_updates)
        if self.pairs < 1 or min(counts) < 0 or self.batch_size < 1:
            raise ConfigError(
                "a warm start needs pairs and batch_size >= 1, and steps and updates >= 0"
            )
        if not 0 <= self.freeze_fraction < 1:
            raise ConfigError("a warm start needs freeze_fraction in [0, 1)")
        if self.anchor < 0 or not 0 < self.anchor_fraction <= 1:
            raise ConfigError("a warm start needs anchor >= 0 and anchor_fraction in (0, 1]")
        if not self.learning_rate > 0:
            raise ConfigError("a warm start needs a positive learning_rate")

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe fields."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> WarmStart:
        """Inverse of :meth:`to_dict`; unknown keys are refused."""
        data = dict(data or {})
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown warm start option(s) {unknown}; known: {sorted(known)}")
        return cls(**data)


@dataclass(frozen=True)
class FineTuneOutcome:
    """The fine-tuned skill and what the warm start did (JSON-safe)."""

    skill: TrainedSkill
    report: dict[str, Any]


def composition_spec(query: Query, specs: Mapping[str, str]) -> str:
    """The TLTL spec a composition's acceptance stands for: each operand's spec (``specs`` by
    ``name@version`` of the pinned query's references) combined as the query combines them."""

    def text(node: QueryNode, top: bool) -> str:
        if isinstance(node, SkillRef):
            label = f"{node.name}@{node.selector}"
            if label not in specs:
                raise ConfigError(f"no spec given for the operand {label}")
            return specs[label] if top else f"({specs[label]})"
        joiner = " & " if isinstance(node, QueryAnd) else " | "
        inner = joiner.join(text(child, False) for child in node.operands)
        return inner if top else f"({inner})"

    return text(query.tree, True)


def _own_networks(skills: Sequence[TrainedSkill], spec: Any, config: TrainingConfig) -> bool:
    """Whether the composition is one skill whose automaton *is* the spec's (states numbered
    alike) and whose trainer shaped its reward as ``config`` does: its networks then take the
    learner's inputs as they are and are copied rather than fitted."""
    if len(skills) != 1 or skills[0].fspa.n_states != spec.n_states:
        return False
    mapping = state_map(language_of(skills[0].fspa), language_of(spec))
    same_potential = (
        getattr(skills[0].config, "potential", lambda: None)()
        == getattr(config, "potential", lambda: None)()
    )
    same_kind = skills[0].config.algorithm == config.algorithm
    return bool(np.array_equal(mapping, np.arange(spec.n_states))) and same_potential and same_kind


def _representatives(mapping: NDArray[np.int64], spec: Any) -> dict[int, int]:
    """A product state for every non-terminal spec state (the first reached of those mapped)."""
    reps: dict[int, int] = {}
    for p, t in enumerate(mapping.tolist()):
        if t >= 0:
            reps.setdefault(int(t), p)
    missing = [q for q in spec.non_terminal_states() if q not in reps]
    if missing:
        raise ConfigError(f"spec states {missing} have no product state of the same residual")
    return {q: reps[q] for q in spec.non_terminal_states()}


def finetune(
    operands: Sequence[Operand],
    query: Query,
    options: CompositionOptions,
    config: TrainingConfig,
    *,
    spec_text: str | None = None,
    warm: WarmStart | None = None,
    progress: ProgressHook | None = None,
    show_progress_bar: bool = False,
    checkpoints: Sequence[int] = (),
    on_checkpoint: CheckpointFn | None = None,
    select_every: int = 0,
    saver: Checkpointer | None = None,
) -> FineTuneOutcome:
    """Train a skill for the composition's spec starting from the composition.

    ``operands`` and ``query`` are the composition's (pinned, in component order), ``options``
    its method and zero-shot settings; ``config`` the trainer's (``sac`` on continuous worlds,
    ``tabular_q`` on worlds with an exact model), its ``budget`` the new environment steps
    (tabular: updates). ``spec_text`` defaults to :func:`composition_spec`. At each step count of
    ``checkpoints`` (continuous learners; 0 is the warm start itself) ``on_checkpoint`` gets the
    skill as it stands. A continuous learner is evaluated every ``select_every`` steps (default
    a fifth of the budget), and the skill returned is the best evaluated model, not
    necessarily the last: a run that gets worse gives back where it was best. ``saver`` saves
    the learner's state as it goes and gives the state to resume from (a resumed run ends
    where an uninterrupted one ends): the tabular learner's every ``saver.every_steps``
    updates, SAC's at episode boundaries of its SAC steps (a loss during the warm start or the
    behaviour steps starts again).
    """
    warm = warm or WarmStart()
    check_compatible(operands, options.accept_mismatched_rewards)
    if len(query.refs) != len(operands):
        raise ConfigError(f"the query names {len(query.refs)} skills, {len(operands)} given")
    skills = [skill_from_bundle(op.bundle) for op in operands]
    if spec_text is None:
        spec_text = composition_spec(
            query, {op.label: s.spec for op, s in zip(operands, skills, strict=True)}
        )
    world_id = skills[0].world_id
    wid, signature, spec = build_fspa(world_id, spec_text)
    prod = product([s.fspa for s in skills], query.acceptance(), lazy=False)
    mapping = state_map(product_language(prod), language_of(spec))
    reps = _representatives(mapping, spec)
    critic = ComposedCritic([s.critic for s in skills], prod, options.method, options.alpha)
    own = _own_networks(skills, spec, config)
    report: dict[str, Any] = {
        "spec": spec_text,
        "warm_start": warm.to_dict(),
        "product_states": prod.n_states,
        "spec_states": spec.n_states,
        "state_map": [int(t) for t in mapping.tolist()],
        "representatives": {str(q): p for q, p in reps.items()},
        "own_networks": own,
    }
    found = get_world(wid)
    world = record_of(found, found.layout)
    # the components' spaces are the world's (they were admitted for it, and compose)
    obs_space, act_space = dict(skills[0].observation_space), dict(skills[0].action_space)
    if isinstance(config, TabularQConfig):
        if critic.discrete is False:
            raise ConfigError("tabular_q fine-tunes compositions of discrete skills")
        env = found.make()
        try:
            learned = _tabular(env, spec, critic, reps, config, warm, progress, report, saver)
        finally:
            env.close()
    elif isinstance(config, SACConfig):
        if critic.discrete:
            raise ConfigError("sac fine-tunes compositions of continuous skills")
        run = _SACRun(
            wid,
            spec,
            skills,
            critic,
            prod,
            (mapping, reps),
            own,
            options,
            config,
            warm,
            report,
        )
        learned = _sac(
            run,
            progress,
            show_progress_bar,
            checkpoints,
            on_checkpoint,
            lambda parts: _assemble(
                parts, spec_text, wid, signature, spec, config, world, obs_space, act_space
            ),
            select_every,
            saver,
        )
    else:
        raise ConfigError(
            f"fine-tuning trains tabular_q (exact-model worlds) or sac, not {config.algorithm}"
        )
    skill = _assemble(learned, spec_text, wid, signature, spec, config, world, obs_space, act_space)
    return FineTuneOutcome(skill, report)


@dataclass(frozen=True)
class _Parts:
    critic: Any
    actor: Any
    replay: Replay
    record: TrainingRecord


def _assemble(
    parts: _Parts,
    spec_text: str,
    wid: str,
    signature: Any,
    spec: Any,
    config: TrainingConfig,
    world: Any,
    obs_space: dict[str, Any],
    act_space: dict[str, Any],
) -> TrainedSkill:
    return TrainedSkill(
        spec_text,
        wid,
        signature,
        spec,
        parts.critic,
        parts.actor,
        parts.replay,
        config,
        parts.record,
        obs_space,
        act_space,
        world_fingerprint=world.fingerprint,
        world_package_versions=world.package_versions,
        observation_layout=world.layout,
        world_identity=world.identity,
    )


# -- exact-model worlds: tabular Q-learning from the composed table ------------------------------


def _tabular(
    env: Any,
    spec: Any,
    critic: ComposedCritic,
    reps: Mapping[int, int],
    config: TabularQConfig,
    warm: WarmStart,
    progress: ProgressHook | None,
    report: dict[str, Any],
    saver: Checkpointer | None = None,
) -> _Parts:
    from skillbank.skills.exact import augment, greedy_policy, success_probability  # noqa: PLC0415
    from skillbank.skills.tabular import q_learning  # noqa: PLC0415

    exact_model = getattr(env.unwrapped, "exact_model", None)
    if exact_model is None:
        raise ConfigError("tabular_q fine-tuning needs a world with an exact model")
    model = exact_model()
    aug = augment(model, spec, config.reward_mode, config.step_penalty)
    table = np.zeros((aug.n_cells, aug.n_q, aug.n_actions))
    if warm.critic:
        cells = np.asarray(aug.cell_obs, dtype=np.float32)
        for q, p in reps.items():
            table[:, q, :] = critic.q_values(cells, np.full(len(cells), p, dtype=np.int64))
        start = success_probability(greedy_policy(table), aug, config.horizon)
        report["warm_exact_success_probability"] = start
    out = q_learning(
        aug,
        config,
        model.width,
        model.height,
        progress,
        initial=table if warm.critic else None,
        checkpoints=saver,
    )
    report["relabelled_transitions"] = 0
    return _Parts(out.critic, None, out.replay, out.record)


# -- continuous worlds: SAC from the distilled actor, fitted critics and relabelled replay -------


class _SACRun:
    """One SAC fine-tuning run (see the module docstring), step by step."""

    def __init__(
        self,
        wid: str,
        spec: Any,
        skills: Sequence[TrainedSkill],
        critic: ComposedCritic,
        prod: ProductFSPA,
        states: tuple[NDArray[np.int64], Mapping[int, int]],
        own: bool,
        options: CompositionOptions,
        config: SACConfig,
        warm: WarmStart,
        report: dict[str, Any],
    ) -> None:
        from skillbank.skills.sb3 import make_env  # noqa: PLC0415 (SB3 loads with training)
        from skillbank.skills.sb3_buffer import fspa_env_of  # noqa: PLC0415
        from skillbank.skills.sb3_model import build_model  # noqa: PLC0415

        self.start = time.perf_counter()
        if warm.actor:  # the distilled actor acts from the first step: no random warm-up
            config = dataclasses.replace(config, learning_starts=0)
        self.wid, self.spec, self.skills, self.critic, self.prod = wid, spec, skills, critic, prod
        self.mapping, self.reps = states
        self.own, self.config, self.warm, self.report = own, config, warm, report
        self.env = make_env(wid, spec, config)
        self.fenv = fspa_env_of(self.env)
        self.model = build_model(config, self.env)
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.low = np.asarray(skills[0].action_space["low"], dtype=np.float64)
        self.high = np.asarray(skills[0].action_space["high"], dtype=np.float64)
        actors = [s.actor for s in skills]
        # the composition acts as it does when served; its choice among the components' own
        # actions (no search around them) labels what the actor imitates
        bounds = (self.low.tolist(), self.high.tolist())
        self.teacher = GPIPolicy(critic, actors, *bounds, options.gpi_config())
        choice = GPIConfig(samples=1, iterations=1, elite=1, noise=0.0)
        self.labeller = GPIPolicy(critic, actors, *bounds, choice)

    def warm_start(self) -> None:
        """The networks and the buffer before any environment step."""
        warm, model = self.warm, self.model
        pairs = _pairs(self.skills, self.fenv, self.spec, self.reps, warm.pairs, self.rng)
        self.pairs = pairs
        self.labels = self._label(pairs.obs, pairs.product_q)
        if self.own and warm.actor and warm.critic:  # the spec's own skill: go on from it
            from skillbank.skills.sb3_weights import load_into_sb3  # noqa: PLC0415

            inner = getattr(self.skills[0].critic, "inner", self.skills[0].critic)
            load_into_sb3(model, inner, self.skills[0].actor)
        elif warm.actor:
            self.report["actor_fit"] = _fit_actor(model, pairs.inputs, self.labels, warm, self.rng)
        if warm.critic and not self.own:
            self.report["critic_fit"] = _fit_critic(
                model,
                pairs,
                self.labels,
                self.critic,
                self.fenv,
                self.config,
                warm,
                self.low,
                self.high,
                self.rng,
            )
        self.report["relabelled_transitions"] = (
            _relabel_into(model, self.skills, self.fenv, self.spec, self.low, self.high)
            if warm.replay
            else 0
        )

    def _label(self, obs: NDArray[np.float64], product_q: NDArray[np.int64]) -> Any:
        return _scaled(self.labeller.act(obs, product_q), self.low, self.high)

    def behave(self) -> int:
        """The behaviour steps: the composition acts, then the distilled actor (DAgger), every
        state labelled by the composition's choice; the actor refitted on them. The steps."""
        from skillbank.skills.sb3 import make_env  # noqa: PLC0415

        steps = min(self.warm.behaviour_steps, self.config.budget)
        if not steps:
            return 0
        # episodes from the task's own start, as served, with the trainer's reward
        plain = dataclasses.replace(self.config, random_automaton_reset=False, curriculum=False)
        env = make_env(self.wid, self.spec, plain)
        try:
            first = steps // 2 if self.warm.actor and not self.own else steps
            rounds = [("composition", first), ("actor", steps - first)]
            visited = []
            for i, (who, n) in enumerate(rounds):
                if n == 0:
                    continue
                seen = _act(self, env, n, student=who == "actor", seed=self.config.seed + i)
                self.report[f"behaviour_{who}"] = seen.summary
                visited.append(seen)
                if self.warm.actor and not self.own:
                    inputs = np.concatenate([self.pairs.inputs] + [v.inputs for v in visited] * 4)
                    labels = np.concatenate([self.labels] + [v.labels for v in visited] * 4)
                    fit = _fit_actor(self.model, inputs, labels, self.warm, self.rng)
                    self.report[f"actor_refit_{who}"] = fit
        finally:
            env.close()
        return steps

    def settle_critics(self) -> None:
        """The learner's own critic updates on the buffer, the actor held."""
        from stable_baselines3.common.logger import Logger  # noqa: PLC0415

        if not self.warm.critic_updates:
            return
        self.model.set_logger(Logger(folder=None, output_formats=[]))  # learn() keeps it
        self.model.actor_frozen = True
        self.model.train(gradient_steps=self.warm.critic_updates, batch_size=self.config.batch_size)
        self.model.actor_frozen = False

    def parts(self, record: TrainingRecord) -> _Parts:
        from skillbank.skills.sb3 import sb3_parts  # noqa: PLC0415

        c, a, replay = sb3_parts(self.model, self.spec, self.config)
        return _Parts(c, a, replay, record)

    def learn(
        self,
        behaved: int,
        progress: ProgressHook | None,
        show_bar: bool,
        at: Callable[[int], None],
        pending: list[int],
        saver: Checkpointer | None = None,
        resumed: TrainerState | None = None,
        extra: Callable[[Any], Extra] | None = None,
    ) -> Any:
        """The remaining budget of SAC: the actor held for ``freeze_fraction`` of it, then
        pulled towards its warm start (``anchor``) while that pull falls to 0. With ``saver``
        its state is saved as a scratch SAC training's is, with what ``extra`` (given the
        anchor's actor) adds; ``resumed`` is a state to go on from."""
        from stable_baselines3.common.callbacks import BaseCallback  # noqa: PLC0415

        from skillbank.skills.sb3_checkpoint import extra_of, learn_resumable  # noqa: PLC0415
        from skillbank.skills.sb3_progress import progress_callback  # noqa: PLC0415

        model, warm = self.model, self.warm
        remaining = self.config.budget - behaved
        frozen = int(warm.freeze_fraction * remaining) if warm.actor else 0
        bar = progress_callback(self.config.budget, progress, show_bar)
        reference = None
        if resumed is not None:  # the anchor's actor, as the run began its SAC steps
            prefix = "anchor."
            reference = {
                k[len(prefix) :]: torch.from_numpy(np.array(v))
                for k, v in extra_of(resumed)[0].items()
                if k.startswith(prefix)
            } or None
        anchor_actor = None
        if warm.actor and warm.anchor > 0:
            span = max(1, int(warm.anchor_fraction * remaining))
            model.actor_anchor, anchor_actor = _anchor(model, warm, frozen, span, reference)

        class _Steps(BaseCallback):
            def _on_step(self) -> bool:
                model.actor_frozen = self.num_timesteps < frozen
                while pending and behaved + self.num_timesteps >= pending[0]:
                    at(pending.pop(0))
                return True

        facts = None if saver is None or extra is None else extra(anchor_actor)
        learn_resumable(
            model, self.config, remaining, bar, saver, resumed, [_Steps()], facts, behaved
        )
        model.actor_anchor, model.actor_frozen = None, False
        return bar


@dataclass
class _Schedule:
    """Where a SAC fine-tuning stands: its behaviour steps, the step counts it evaluates at
    (``chosen``) and hands snapshots at (``wanted``), those still to come (``pending``), and
    the best evaluated model so far (``[success, steps, parts]``)."""

    behaved: int = 0
    chosen: set[int] = dataclasses.field(default_factory=set)
    wanted: set[int] = dataclasses.field(default_factory=set)
    pending: list[int] = dataclasses.field(default_factory=list)
    best: list[Any] = dataclasses.field(default_factory=list)
    #: the best model's bundle bytes, and the parts they were made of (made again only when
    #: the best model changes, not at every checkpoint)
    _best_zip: tuple[Any, NDArray[np.uint8]] | None = None

    def extra(
        self, report: dict[str, Any], assemble: Callable[[_Parts], TrainedSkill]
    ) -> Callable[[Any], Extra]:
        """What a checkpoint keeps of the fine-tuning (given the anchor's actor)."""

        def with_anchor(anchor_actor: Any) -> Extra:
            def facts() -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
                arrays: dict[str, NDArray[Any]] = {}
                if anchor_actor is not None:
                    for key, value in anchor_actor.state_dict().items():
                        arrays[f"anchor.{key}"] = value.detach().cpu().numpy().copy()
                if self.best:
                    if self._best_zip is None or self._best_zip[0] is not self.best[2]:
                        self._best_zip = (self.best[2], skill_bytes(assemble(self.best[2])))
                    arrays["best"] = self._best_zip[1]
                return arrays, {
                    "finetune": True,
                    "behaved": self.behaved,
                    "chosen": sorted(self.chosen),
                    "pending": list(self.pending),
                    "wanted": sorted(self.wanted),
                    "best": self.best[:2],
                    "report": plain(report),
                }

            return facts

        return with_anchor

    def resume(self, state: TrainerState, report: dict[str, Any]) -> None:
        """Put back what :meth:`extra` kept in ``state`` (``report`` filled in place)."""
        from skillbank.skills.sb3_checkpoint import extra_of  # noqa: PLC0415 (SB3 loads)

        arrays, facts = extra_of(state)
        if not facts.get("finetune"):
            raise ArtifactError("the checkpoint is not a fine-tuning's")
        report.clear()
        report.update(facts["report"])
        if facts["best"]:
            skill = skill_of(arrays["best"])
            parts = _Parts(skill.critic, skill.actor, skill.replay, skill.record)
            self.best[:] = [float(facts["best"][0]), int(facts["best"][1]), parts]
        self.behaved = int(facts["behaved"])
        self.chosen = {int(c) for c in facts["chosen"]}
        self.wanted = {int(w) for w in facts["wanted"]}
        self.pending[:] = [int(p) for p in facts["pending"]]


def _warm_phases(
    run: _SACRun,
    plan: _Schedule,
    every: int,
    snapshot: Callable[[int], None],
    at: Callable[[int], None],
) -> None:
    """The warm start, the behaviour steps and the critics settled; the evaluation points
    planned from the behaviour steps on, those already passed done."""
    budget = run.config.budget
    run.warm_start()
    if 0 in plan.wanted:
        snapshot(0)
        plan.wanted.discard(0)
    plan.behaved = behaved = run.behave()
    run.settle_critics()
    run.report["warm_start_s"] = time.perf_counter() - run.start
    plan.chosen = {behaved, budget, *range(behaved, budget + 1, every)}
    plan.pending[:] = sorted(plan.wanted | plan.chosen)
    while plan.pending and plan.pending[0] <= behaved:
        at(plan.pending.pop(0))


def _sac(
    run: _SACRun,
    progress: ProgressHook | None,
    show_progress_bar: bool,
    checkpoints: Sequence[int],
    on_checkpoint: CheckpointFn | None,
    assemble: Callable[[_Parts], TrainedSkill],
    select_every: int = 0,
    saver: Checkpointer | None = None,
) -> _Parts:
    """Warm start, behaviour steps, critics settled, then SAC; the model is evaluated
    (``config.eval_episodes`` deterministic episodes of seeds no validation uses) after the
    behaviour steps, every ``select_every`` steps (default a fifth of the budget) and at the
    end, and the best of those (the first on ties) is the skill kept. With ``saver`` the SAC
    steps save checkpoints (:mod:`skillbank.compose.finetune_state`), and a run given one to
    resume from goes on from it, past its warm start."""
    from skillbank.skills.sb3 import evaluate, make_env  # noqa: PLC0415

    config, report = run.config, run.report
    eval_env = make_env(run.wid, run.spec, config, training=False)
    every = select_every if select_every > 0 else max(1, config.budget // 5)
    plan = _Schedule(wanted={int(c) for c in checkpoints if 0 <= int(c) <= config.budget})
    report["selection"] = []

    def snapshot(steps: int) -> None:
        if on_checkpoint is not None:
            record = TrainingRecord(
                config.algorithm, steps, time.perf_counter() - run.start, 0, 0, 0
            )
            on_checkpoint(steps, assemble(run.parts(record)))

    def select(steps: int) -> None:
        rate, mean_ret, _ = evaluate(
            run.model, eval_env, config.eval_episodes, config.seed + 10_000
        )
        report["selection"].append([steps, rate, mean_ret])
        if progress is not None:
            progress(TrainingProgress(steps, config.budget, mean_ret, rate))
        if not plan.best or rate > plan.best[0]:
            record = TrainingRecord(
                config.algorithm,
                config.budget,
                0.0,
                config.eval_episodes,
                rate,
                mean_ret,
            )
            plan.best[:] = [rate, steps, run.parts(record)]

    def at(steps: int) -> None:
        if steps in plan.wanted:
            snapshot(steps)
        if steps in plan.chosen:
            select(steps)

    resumed = saver.resume() if saver is not None else None
    if resumed is None:
        _warm_phases(run, plan, every, snapshot, at)
    else:
        plan.resume(resumed, report)
    extra = plan.extra(report, assemble)
    bar = run.learn(
        plan.behaved, progress, show_progress_bar, at, plan.pending, saver, resumed, extra
    )
    while plan.pending:
        at(plan.pending.pop(0))
    train_time = time.perf_counter() - run.start
    eval_env.close()
    run.env.close()
    rate, steps, parts = plan.best
    report["kept_steps"] = steps
    record = TrainingRecord(
        algorithm=config.algorithm,
        budget=config.budget,
        wall_time_s=time.perf_counter() - run.start,
        eval_episodes=config.eval_episodes,
        eval_success_rate=rate,
        eval_mean_return=parts.record.eval_mean_return,
        return_curve=summarise_curve(bar.steps, bar.returns),
        metrics={
            "train_time_s": train_time,
            "warm_start_s": float(report["warm_start_s"]),
            "kept_steps": float(steps),
        },
    )
    logger.info("fine-tuned %s: success %.3f at %d steps", run.spec.formula_text, rate, steps)
    return _Parts(parts.critic, parts.actor, parts.replay, record)


def _scaled(actions: NDArray[Any], low: NDArray[np.float64], high: NDArray[np.float64]) -> Any:
    """World-unit actions in the learner's [-1, 1] (inside, for the squashing's sake)."""
    return np.clip(2.0 * (np.asarray(actions) - low) / (high - low) - 1.0, -0.999, 0.999)


def _anchor(
    model: Any,
    warm: WarmStart,
    after: int,
    steps: int,
    reference: Mapping[str, torch.Tensor] | None = None,
) -> tuple[Callable[[torch.Tensor], torch.Tensor], Any]:
    """The actor's pull towards a frozen copy of itself as it is now (or with the weights
    ``reference``: a resumed run's), weighted by ``warm.anchor`` falling linearly to 0 over
    ``steps`` of the learner's steps from ``after``; and that copy."""
    frozen = copy.deepcopy(model.actor)
    if reference is not None:
        frozen.load_state_dict(reference, strict=True)
    for param in frozen.parameters():
        param.requires_grad_(False)

    def pull(obs: torch.Tensor) -> torch.Tensor:
        weight = warm.anchor * min(1.0, max(0.0, 1.0 - (model.num_timesteps - after) / steps))
        if weight == 0.0:
            return torch.zeros(())
        with torch.no_grad():
            reference = torch.tanh(frozen.get_action_dist_params(obs)[0])
        mean = torch.tanh(model.actor.get_action_dist_params(obs)[0])
        return weight * torch.mean((mean - reference) ** 2)

    return pull, frozen


@dataclass(frozen=True)
class _Visited:
    inputs: NDArray[np.float32]
    labels: NDArray[np.float64]
    summary: dict[str, Any]


def _act(run: _SACRun, env: Any, steps: int, *, student: bool, seed: int) -> _Visited:
    """``steps`` environment steps acted by the composition (or, ``student``, by the learner's
    actor), stored in the learner's buffer as its own steps would be (counterfactual and
    hindsight copies included); the augmented observations visited and the composition's
    choice there.

    The composition reads product states: an episode starting in spec state ``q`` starts in
    the product state of ``q``'s residual, and the product then steps beside the spec's
    automaton.
    """
    from skillbank.skills.sb3_buffer import fspa_env_of  # noqa: PLC0415

    buf, prod, fenv = run.model.replay_buffer, run.prod, fspa_env_of(env)
    n = int(fenv.signature.dim)
    inputs: list[NDArray[np.float32]] = []
    labels: list[NDArray[np.float64]] = []
    episodes = successes = mismatched = 0

    def begin(info: Mapping[str, Any]) -> int:
        q = int(info["fspa_state"])
        return run.reps[q] if q in run.reps else int(np.flatnonzero(run.mapping == q)[0])

    obs, info = env.reset(seed=seed + 20_000)
    p = begin(info)
    for _ in range(steps):
        mismatched += int(run.mapping[p] != int(info["fspa_state"]))
        state = obs[None, :n].astype(np.float64)
        label = run._label(state, np.array([p]))[0]
        if student:
            action = np.asarray(run.model.predict(obs, deterministic=False)[0], dtype=np.float64)
            scaled = _scaled(action, run.low, run.high)
        else:
            action = run.teacher.act(state, np.array([p]))[0]
            scaled = _scaled(action, run.low, run.high)
        inputs.append(np.asarray(obs, dtype=np.float32))
        labels.append(label)
        nxt, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        done = bool(terminated or truncated)
        buf.add(
            obs[None, :],
            nxt[None, :],
            np.asarray(scaled, dtype=np.float32)[None, :],
            np.array([reward], dtype=np.float32),
            np.array([done]),
            [{"TimeLimit.truncated": bool(truncated and not terminated), **info}],
        )
        if done:
            episodes += 1
            successes += int(bool(info.get("satisfied")))
            obs, info = env.reset()
            p = begin(info)
        else:
            obs = nxt
            p = prod.step(p, obs[:n])
    summary = {
        "steps": steps,
        "episodes_finished": episodes,
        "successes": successes,
        "product_spec_mismatches": mismatched,
    }
    return _Visited(np.stack(inputs), np.stack(labels), summary)


@dataclass(frozen=True)
class _Pairs:
    obs: NDArray[np.float64]  # world observations
    spec_q: NDArray[np.int64]
    product_q: NDArray[np.int64]
    inputs: NDArray[np.float32]  # obs ++ the spec state's code


def _pairs(
    skills: Sequence[TrainedSkill],
    fenv: Any,
    spec: Any,
    reps: Mapping[int, int],
    n: int,
    rng: np.random.Generator,
) -> _Pairs:
    pool = np.concatenate(
        [np.concatenate([s.replay.obs, s.replay.next_obs]) for s in skills], axis=0
    )
    if len(pool) == 0:
        raise ConfigError("the components store no replay: nothing to fit the warm start on")
    obs = pool[rng.integers(len(pool), size=n)].astype(np.float64)
    states = np.array(sorted(reps), dtype=np.int64)
    spec_q = states[rng.integers(len(states), size=n)]
    product_q = np.array([reps[int(q)] for q in spec_q], dtype=np.int64)
    codes = np.stack([fenv.encode_state(np.zeros(obs.shape[1]), int(q)) for q in states])
    lookup = {int(q): i for i, q in enumerate(states)}
    inputs = codes[[lookup[int(q)] for q in spec_q]].astype(np.float32)
    inputs[:, : obs.shape[1]] = obs
    return _Pairs(obs, spec_q, product_q, inputs)


def _batches(n: int, warm: WarmStart, rng: np.random.Generator) -> Any:
    for _ in range(warm.updates):
        yield torch.from_numpy(rng.integers(n, size=min(warm.batch_size, n)))


def _fit_actor(
    model: Any,
    inputs: NDArray[np.float32],
    targets: NDArray[np.float64],
    warm: WarmStart,
    rng: np.random.Generator,
) -> dict[str, float]:
    """Regress SAC's squashed mean on the composed policy's actions (and its log std on
    ``warm.log_std``); the mean squared error of the actions before and after."""
    actor = model.actor
    x = torch.from_numpy(inputs)
    y = torch.from_numpy(targets.astype(np.float32))
    optimiser = torch.optim.Adam(actor.parameters(), lr=warm.learning_rate)

    def error() -> float:
        with torch.no_grad():
            mean, _, _ = actor.get_action_dist_params(x)
            return float(torch.mean((torch.tanh(mean) - y) ** 2))

    before = error()
    for idx in _batches(len(x), warm, rng):
        mean, log_std, _ = actor.get_action_dist_params(x[idx])
        loss = torch.mean((torch.tanh(mean) - y[idx]) ** 2)
        loss = loss + 0.1 * torch.mean((log_std - warm.log_std) ** 2)
        optimiser.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        optimiser.step()
    return {"action_mse_before": before, "action_mse_after": error()}


def _fit_critic(
    model: Any,
    pairs: _Pairs,
    scaled: NDArray[np.float64],
    composed: ComposedCritic,
    fenv: Any,
    config: SACConfig,
    warm: WarmStart,
    low: NDArray[np.float64],
    high: NDArray[np.float64],
    rng: np.random.Generator,
) -> dict[str, float]:
    """Regress SAC's critics (and targets) on the composed critic, at the composition's own
    actions and at uniform ones; the mean squared error before and after."""
    n = len(pairs.obs)
    uniform = rng.uniform(-1.0, 1.0, size=scaled.shape)
    actions = np.concatenate([scaled, uniform])
    obs = np.concatenate([pairs.obs, pairs.obs])
    product_q = np.concatenate([pairs.product_q, pairs.product_q])
    spec_q = np.concatenate([pairs.spec_q, pairs.spec_q])
    world_actions = low + (actions + 1.0) * (high - low) / 2.0
    target = composed.q_values(obs, product_q, world_actions)
    weights = config.potential()
    if weights is not None:  # the learner's critic is the shaped reward's: Q - Phi
        from skillbank.automata.shaping import ShapingPotential  # noqa: PLC0415

        target = target - ShapingPotential(fenv.automaton, weights)(spec_q, obs)
    x = torch.from_numpy(np.concatenate([pairs.inputs, pairs.inputs]))
    a = torch.from_numpy(actions.astype(np.float32))
    y = torch.from_numpy(target.astype(np.float32))
    critic = model.critic
    optimiser = torch.optim.Adam(critic.parameters(), lr=warm.learning_rate)

    def error() -> float:
        with torch.no_grad():
            return float(sum(torch.mean((q.reshape(-1) - y) ** 2) for q in critic(x, a)) / 2)

    before = error()
    for idx in _batches(2 * n, warm, rng):
        loss = sum(torch.mean((q.reshape(-1) - y[idx]) ** 2) for q in critic(x[idx], a[idx]))
        optimiser.zero_grad()
        loss.backward()  # type: ignore[union-attr]
        optimiser.step()
    model.critic_target.load_state_dict(critic.state_dict())
    return {"q_mse_before": before, "q_mse_after": error(), "target_mean": float(y.mean())}


def _relabel_into(
    model: Any,
    skills: Sequence[TrainedSkill],
    fenv: Any,
    spec: Any,
    low: NDArray[np.float64],
    high: NDArray[np.float64],
) -> int:
    """Write every component transition, read from every non-terminal spec state with the
    trainer's reward, into the learner's replay buffer; the rows written."""
    from skillbank.sim.relabel import transitions_from  # noqa: PLC0415
    from skillbank.skills.sb3_buffer import put_rows  # noqa: PLC0415

    buf = model.replay_buffer
    sources = [int(q) for q in spec.non_terminal_states()]
    codes = [fenv._facts(q)[0] for q in range(spec.n_states)]
    written = 0
    for skill in skills:
        replay = skill.replay
        m = len(replay)
        if m == 0:
            continue
        states = replay.obs.astype(np.float64)
        nexts = replay.next_obs.astype(np.float64)
        scaled = np.clip(2.0 * (replay.actions - low) / (high - low) - 1.0, -1.0, 1.0)
        for q in sources:
            q2s, rewards, ends = transitions_from(fenv, [q] * m, states, nexts, [False] * m)
            rows = min(m, buf.buffer_size - written)
            if rows <= 0:
                return written
            put_rows(
                buf,
                (states[:rows], nexts[:rows]),
                ([codes[q]] * rows, [codes[q2] for q2 in q2s[:rows]]),
                scaled[:rows],
                rewards[:rows],
                ends[:rows],
                [False] * rows,
            )
            written += rows
    return written
