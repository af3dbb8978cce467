"""One typed, documented, frozen config per training entry point (stored with each skill).

Each config knows its ``algorithm`` name and round-trips through ``to_dict``/``from_dict``
(JSON-safe; unknown keys and wrong types are refused with ConfigError, naming close matches).
Defaults follow the thesis (theory sec 5): discount 0.95, learning rate 0.1, horizon 200 and
random exploration for tabular Q-learning on the grid world; 300-200-100 ReLU networks for the
plates worlds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

from skillbank.automata.shaping import Potential
from skillbank.errors import ConfigError, close_matches

REWARD_MODES = ("indicator", "dense")

C = TypeVar("C", bound="_ConfigBase")


@dataclass(frozen=True)
class _ConfigBase:
    algorithm: ClassVar[str] = ""
    #: the field holding the run's budget (updates, iterations or environment steps)
    budget_field: ClassVar[str] = "budget"

    def __post_init__(self) -> None:
        self._validate()

    def _validate(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("discount",) and not 0.0 <= value < 1.0:
                raise ConfigError(f"{self.algorithm}: discount must lie in [0, 1), got {value}")
            if f.name == "reward_mode" and value not in REWARD_MODES:
                raise ConfigError(
                    f"{self.algorithm}: reward_mode must be one of {REWARD_MODES}, got {value!r}"
                )
            positive = ("horizon", "n_updates", "n_envs", "eval_episodes", "budget", "batch_size")
            if f.name in positive and value < 1:
                raise ConfigError(f"{self.algorithm}: {f.name} must be positive, got {value}")
            if f.name in ("learning_rate", "lr_final") and value is not None and not value > 0.0:
                raise ConfigError(f"{self.algorithm}: {f.name} must be positive, got {value}")
            if f.name in ("curriculum_fraction", "curriculum_probability") and not 0 < value <= 1:
                raise ConfigError(f"{self.algorithm}: {f.name} must lie in (0, 1]")

    @property
    def steps(self) -> int:
        """The run's budget: the value of :attr:`budget_field`."""
        value: int = getattr(self, self.budget_field)
        return value

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form, with the algorithm name under ``"algorithm"``."""
        out: dict[str, Any] = {"algorithm": self.algorithm}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls: type[C], data: dict[str, Any]) -> C:
        """Validated inverse of :meth:`to_dict`."""
        data = dict(data)
        algo = data.pop("algorithm", cls.algorithm)
        if algo != cls.algorithm:
            raise ConfigError(f"config is for {algo!r}, not {cls.algorithm!r}")
        known = {f.name: f for f in dataclasses.fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key not in known:
                hint = close_matches(key, known)
                extra = f"; did you mean {', '.join(map(repr, hint))}?" if hint else ""
                raise ConfigError(f"{cls.algorithm}: unknown config key {key!r}{extra}")
            kwargs[key] = _coerce(cls.algorithm, key, known[key], value)
        return cls(**kwargs)


def _coerce(algo: str, key: str, f: dataclasses.Field[Any], value: Any) -> Any:
    """Check a JSON value against the field's declared type (int/float/bool/str/tuple)."""
    type_text = str(f.type)
    if type_text.startswith("tuple"):
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            raise ConfigError(f"{algo}: {key} must be a list of integers, got {value!r}")
        return tuple(value)
    checks: dict[str, tuple[type, ...]] = {
        "int": (int,),
        "float": (int, float),
        "bool": (bool,),
        "str": (str,),
        "float | None": (int, float, type(None)),
        "int | None": (int, type(None)),
    }
    allowed = checks.get(type_text)
    bad_bool = isinstance(value, bool) and type_text != "bool"
    if allowed is not None and (bad_bool or not isinstance(value, allowed)):
        raise ConfigError(f"{algo}: {key} must be {type_text}, got {value!r}")
    if type_text == "float" and value is not None:
        return float(value)
    return value


@dataclass(frozen=True)
class TabularQConfig(_ConfigBase):
    """Tabular Q-learning on the FSPA-augmented grid MDP (Watkins; the thesis' settings).

    ``Q(s,q,a) += lr * (r + discount * (1 - terminal') * max_a' Q(s',q',a') - Q(s,q,a))``
    under a uniformly random behaviour policy, with ``n_envs`` episodes stepped in parallel.
    Duplicate ``(s, q, a)`` entries within one parallel step are averaged.

    :param discount: the thesis' 0.95.
    :param learning_rate: the thesis' 0.1 (constant unless ``lr_final`` is set).
    :param lr_final: if set, the rate decays linearly to it over the run (sharper estimates).
    :param horizon: episode length (the thesis' 200); episodes are truncated, not terminated.
    :param n_updates: total single-transition updates (all parallel episodes together).
    :param n_envs: parallel episodes per numpy step.
    :param random_automaton_reset: start episodes in a uniformly random (cell, non-terminal q)
        so every augmented state is visited; otherwise in (random cell, q0 after reading it).
    :param reward_mode: ``"indicator"`` (the thesis' Eq. 6.3) or ``"dense"`` (robustness).
    :param step_penalty: subtracted from every reward.
    :param eval_episodes: sampled greedy episodes for the training record.
    """

    algorithm: ClassVar[str] = "tabular_q"
    budget_field: ClassVar[str] = "n_updates"
    discount: float = 0.95
    learning_rate: float = 0.1
    lr_final: float | None = 0.01
    horizon: int = 200
    n_updates: int = 4_000_000
    n_envs: int = 512
    random_automaton_reset: bool = True
    reward_mode: str = "indicator"
    step_penalty: float = 0.0
    eval_episodes: int = 200
    replay_size: int = 50_000
    seed: int = 0


@dataclass(frozen=True)
class ValueIterationConfig(_ConfigBase):
    """Value iteration on the exact model (ground truth).

    ``Q(s,q,a) = sum_s' P(s,a,s') [r(q,s') + discount (1 - terminal(q')) max_a' Q(s',q',a')]``
    iterated until the sup-norm change is below ``tol``.
    """

    algorithm: ClassVar[str] = "value_iteration"
    budget_field: ClassVar[str] = "max_iterations"
    discount: float = 0.95
    tol: float = 1e-10
    max_iterations: int = 10_000
    horizon: int = 200
    reward_mode: str = "indicator"
    step_penalty: float = 0.0
    eval_episodes: int = 200
    seed: int = 0


@dataclass(frozen=True)
class _DeepConfig(_ConfigBase):
    """Common fields of the Stable-Baselines3 trainers.

    :param discount: the discount factor ``gamma`` of the augmented MDP.
    :param learning_rate: the optimisers' learning rate.
    :param budget: environment steps (SB3's ``total_timesteps``).
    :param batch_size: transitions per gradient step.
    :param buffer_size: capacity of SB3's replay buffer, in transitions.
    :param learning_starts: random-action steps before the first gradient step.
    :param train_freq: environment steps between updates.
    :param gradient_steps: gradient steps per update.
    :param net_arch: hidden layer sizes of every network (the thesis' 300-200-100).
    :param reward_mode: FSPAEnv's reward, ``"indicator"`` (the thesis' Eq. 6.3) or
        ``"dense"`` (robustness).
    :param step_penalty: subtracted on every training step.
    :param terminal_bonus: added on entering a final automaton state (FSPAEnv's option).
    :param trap_penalty: subtracted on entering the trap.
    :param curriculum: reverse curriculum of FSPAEnv (start near progress-making states, widen).
    :param curriculum_fraction: fraction of the budget over which the curriculum widens fully.
    :param curriculum_probability: share of training episodes that start by the curriculum.
    :param random_automaton_reset: reset into a random non-terminal automaton state.
    :param eval_episodes: greedy episodes on the plain (no curriculum) env for the record.
    :param horizon: episode length of the world.
    :param replay_keep: transitions kept in the skill's replay arrays (the most recent ones).
    :param seed: seed of the learner, the environment and the evaluation episodes.
    :param shaping: add the potential-based shaping term of
        :mod:`skillbank.automata.shaping` to the training reward (continuous learners only).
        The optimal policies stay the same; the stored critic is read back as the task reward's
        critic, ``Q = Q_shaped + Phi`` (:class:`skillbank.skills.shaped.ShapedCritic`).
    :param shaping_hop_weight: the potential's value of one literal of remaining progress.
    :param shaping_distance_weight: the potential's value of one unit of robustness.
    :param shaping_clip: robustness below ``-shaping_clip`` counts as ``-shaping_clip``.
    :param counterfactual: store every world transition once per non-terminal automaton state
        (counterfactual experience; :meth:`skillbank.sim.FSPAEnv.counterfactuals`), so each
        stage of the task learns from every step taken. The skill's replay keeps the observed
        transitions only.
    :param hindsight: relabelled copies of each step (HER's "future" strategy over the
        world's goal fields, the plates; each copy from every non-terminal automaton state);
        0 for none. Needs a world that declares ``goal_fields``.
    """

    discount: float = 0.95
    learning_rate: float = 3e-4
    budget: int = 100_000
    batch_size: int = 256
    buffer_size: int = 1_000_000
    learning_starts: int = 1_000
    train_freq: int = 1
    gradient_steps: int = 1
    net_arch: tuple[int, ...] = (300, 200, 100)
    reward_mode: str = "indicator"
    step_penalty: float = 0.0
    terminal_bonus: float = 0.0
    trap_penalty: float = 0.0
    curriculum: bool = False
    curriculum_fraction: float = 0.5
    curriculum_probability: float = 0.8
    random_automaton_reset: bool = False
    horizon: int = 100
    eval_episodes: int = 100
    replay_keep: int = 100_000
    seed: int = 0
    shaping: bool = False
    shaping_hop_weight: float = 1.0
    shaping_distance_weight: float = 1.0
    shaping_clip: float = 1.0
    counterfactual: bool = False
    hindsight: int = 0

    def _validate(self) -> None:
        super()._validate()
        if self.shaping:
            self.potential()  # the weights' own checks
        if self.hindsight < 0:
            raise ConfigError(f"{self.algorithm}: hindsight must be >= 0, got {self.hindsight}")

    def potential(self) -> Any:
        """The shaping potential's weights, or ``None`` without shaping."""
        if not self.shaping:
            return None
        return Potential(self.shaping_hop_weight, self.shaping_distance_weight, self.shaping_clip)


@dataclass(frozen=True)
class DQNConfig(_DeepConfig):
    """SB3 DQN (Mnih et al. 2015) for discrete worlds; epsilon-greedy exploration.

    :param exploration_fraction: fraction of the budget over which epsilon falls to its final
        value.
    :param exploration_final_eps: the final exploration rate epsilon.
    :param target_update_interval: environment steps between target network updates.
    """

    algorithm: ClassVar[str] = "dqn"
    learning_rate: float = 1e-3
    budget: int = 50_000
    batch_size: int = 128
    buffer_size: int = 100_000
    net_arch: tuple[int, ...] = (64, 64)
    exploration_fraction: float = 0.5
    exploration_final_eps: float = 0.05
    target_update_interval: int = 500
    train_freq: int = 4
    horizon: int = 200
    random_automaton_reset: bool = True

    def _validate(self) -> None:
        super()._validate()
        if self.shaping:
            # a discrete skill's critic goes into greedy policies, whose standalone runtime
            # evaluates the stored critic as it is, without the potential
            raise ConfigError("dqn: shaping is for the continuous learners (sac, td3, ddpg)")


#: The gradient steps :class:`SACConfig` offers.
SAC_UPDATES = ("lean", "sb3", "lean_bf16")


@dataclass(frozen=True)
class SACConfig(_DeepConfig):
    """SB3 SAC (Haarnoja et al. 2018) with automatic entropy tuning.

    :param tau: the target networks' soft update rate (Polyak averaging).
    :param ent_coef: SB3's entropy coefficient; ``"auto_0.01"`` tunes it automatically from
        0.01. With the default start of 1.0 the entropy bonus dwarfs the sparse automaton
        rewards of the plates worlds and SAC learned nothing in 10K steps of a single reach
        (``F psi_r``); started at 0.01 it reached 15% in 8K steps on the same budget.
    :param update: ``"lean"``: SB3's gradient step with less work and fused Adam
        (:mod:`skillbank.skills.sb3_sac`); ``"sb3"``: SB3's own; ``"lean_bf16"``: the lean
        step with the hidden layers' matrix products in bfloat16. Configs stored before this
        field existed were trained with ``"sb3"``.
    """

    algorithm: ClassVar[str] = "sac"
    tau: float = 0.005
    ent_coef: str = "auto_0.01"
    update: str = "lean"

    def _validate(self) -> None:
        super()._validate()
        if self.update not in SAC_UPDATES:
            raise ConfigError(f"sac: update must be one of {SAC_UPDATES}, got {self.update!r}")


@dataclass(frozen=True)
class TD3Config(_DeepConfig):
    """SB3 TD3 (Fujimoto et al. 2018): twin critics, delayed policy, target smoothing.

    :param tau: the target networks' soft update rate (Polyak averaging).
    :param action_noise_std: standard deviation of the Gaussian exploration noise, as a
        fraction of half the action range.
    """

    algorithm: ClassVar[str] = "td3"
    tau: float = 0.005
    action_noise_std: float = 0.1


@dataclass(frozen=True)
class DDPGConfig(_DeepConfig):
    """SB3 DDPG (Lillicrap et al. 2015): one critic, deterministic actor.

    :param tau: the target networks' soft update rate (Polyak averaging).
    :param action_noise_std: standard deviation of the Gaussian exploration noise, as a
        fraction of half the action range.
    """

    algorithm: ClassVar[str] = "ddpg"
    tau: float = 0.005
    action_noise_std: float = 0.1


#: The SAC settings that learn the plates tasks at a CPU budget, as the zoo's skills were trained
#: (``bench/train_zoo.sh``): potential-based shaping, counterfactual automaton states and
#: hindsight plates, a faster learning rate and target update than SB3's defaults, no reverse
#: curriculum, and the zoo's shared reward (indicator, discount 0.95, terminal bonus 10; theory
#: sec. 3 says why the bonus). ``SACConfig(budget=..., **PLATES_SAC)``.
PLATES_SAC: dict[str, Any] = {
    "terminal_bonus": 10.0,
    "replay_keep": 10_000,
    "shaping": True,
    "shaping_hop_weight": 5.0,
    "shaping_distance_weight": 5.0,
    "counterfactual": True,
    "hindsight": 1,
    "learning_rate": 1e-3,
    "tau": 0.05,
    "random_automaton_reset": True,
    "curriculum": False,
}

#: The configs of the Stable-Baselines3 trainers (:mod:`skillbank.skills.sb3`).
DeepConfig = DQNConfig | SACConfig | TD3Config | DDPGConfig

TrainingConfig = (
    TabularQConfig | ValueIterationConfig | DQNConfig | SACConfig | TD3Config | DDPGConfig
)

CONFIG_TYPES: dict[str, type[_ConfigBase]] = {
    cls.algorithm: cls
    for cls in (TabularQConfig, ValueIterationConfig, DQNConfig, SACConfig, TD3Config, DDPGConfig)
}


def budget_field(algorithm: str) -> str:
    """The config field holding ``algorithm``'s budget (``n_updates`` for tabular Q-learning,
    ``max_iterations`` for value iteration, ``budget`` for the SB3 learners)."""
    cls = CONFIG_TYPES.get(algorithm)
    if cls is None:
        hint = close_matches(algorithm, CONFIG_TYPES)
        extra = f"; did you mean {', '.join(map(repr, hint))}?" if hint else ""
        raise ConfigError(f"unknown training algorithm {algorithm!r}{extra}")
    return cls.budget_field


def _agree(data: dict[str, Any], key: str, value: Any, what: str) -> None:
    if key in data and data[key] != value:
        raise ConfigError(
            f"{what} {value!r} disagrees with config.{key} {data[key]!r}; give one of them",
            field=what,
        )


def training_config(
    algorithm: str,
    options: Mapping[str, Any] | None = None,
    budget: int | None = None,
    seed: int | None = None,
) -> TrainingConfig:
    """The config of ``algorithm`` from ``options`` (its fields, as JSON), with ``budget`` in
    the algorithm's budget field (:func:`budget_field`) and ``seed`` set where given: each
    must agree with the same field in ``options`` if that has it. :class:`ConfigError` on
    unknown keys, wrong types and bad values."""
    if options is not None and not isinstance(options, Mapping):
        raise ConfigError("config must be a JSON object of training options", field="config")
    data = dict(options or {})
    _agree(data, "algorithm", algorithm, "algorithm")
    field = budget_field(algorithm)
    for what, key, value in (("budget", field, budget), ("seed", "seed", seed)):
        if value is None:
            continue
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{what} must be an integer, got {value!r}", field=what)
        _agree(data, key, value, what)
        data[key] = value
    return config_from_dict({**data, "algorithm": algorithm})


def config_from_dict(data: dict[str, Any]) -> TrainingConfig:
    """The config stored in a skill, by its ``"algorithm"`` key."""
    algo = data.get("algorithm")
    cls = CONFIG_TYPES.get(str(algo))
    if cls is None:
        hint = close_matches(str(algo), CONFIG_TYPES)
        extra = f"; did you mean {', '.join(map(repr, hint))}?" if hint else ""
        raise ConfigError(f"unknown training algorithm {algo!r}{extra}")
    return cls.from_dict(data)  # type: ignore[return-value]
