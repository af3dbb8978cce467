"""``skillbank skill export``: a user's own trained SB3 model plus its spec, as a bundle.

Users who train with their own scripts on :class:`skillbank.sim.FSPAEnv` register their skills
this way. Only the model's weights (and, for a model object, its replay buffer) are kept.

**Security.** Loading an SB3 ``.zip`` runs SB3's own loader, which unpickles parts of the file.
That is acceptable for the user's own local file on the user's own machine, and nowhere else:
never call :func:`load_sb3_model` (or :func:`export_sb3` with a path) on anything uploaded or
downloaded. The registry only ever accepts bundles, which are read without unpickling.
"""

from __future__ import annotations

import json
import logging
import os
import zipfile
from pathlib import Path
from typing import Any

import stable_baselines3 as sb3

from skillbank.errors import ArtifactError, ConfigError
from skillbank.skills.bundle import save_bundle
from skillbank.skills.config import DDPGConfig, DQNConfig, SACConfig, TD3Config
from skillbank.skills.record import TrainingRecord
from skillbank.skills.sb3_env import make_env
from skillbank.skills.sb3_eval import evaluate
from skillbank.skills.sb3_parts import sb3_parts
from skillbank.skills.sb3_weights import critic_hidden, sb3_algorithm
from skillbank.skills.skill import TrainedSkill, build_fspa, to_bundle, world_spaces

logger = logging.getLogger(__name__)

_POLICY_MODULES = {
    "stable_baselines3.dqn.policies": "dqn",
    "stable_baselines3.sac.policies": "sac",
    "stable_baselines3.td3.policies": "td3",
}
_CONFIGS = {"dqn": DQNConfig, "sac": SACConfig, "td3": TD3Config, "ddpg": DDPGConfig}


def _algorithm_of_zip(path: Path) -> str:
    """The algorithm of an SB3 zip from its plain-JSON ``data`` member (nothing unpickled)."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise ArtifactError(f"{path} is not a Stable-Baselines3 model zip: {exc}") from exc
    module = str(data.get("policy_class", {}).get("__module__", ""))
    algo = _POLICY_MODULES.get(module)
    if algo is None:
        raise ConfigError(f"unsupported SB3 policy module {module!r} (DQN, SAC, TD3, DDPG only)")
    kwargs_text = str(data.get("policy_kwargs", {}))
    # DDPG is TD3 with a single critic.
    if algo == "td3" and "'n_critics': 1" in kwargs_text:
        return "ddpg"
    return algo


def load_sb3_model(path: str | os.PathLike[str], algorithm: str | None = None) -> Any:
    """Load the user's own SB3 model file with SB3's loader (never for uploaded files)."""
    p = Path(path)
    algo = algorithm or _algorithm_of_zip(p)
    classes: dict[str, Any] = {"dqn": sb3.DQN, "sac": sb3.SAC, "td3": sb3.TD3, "ddpg": sb3.DDPG}
    if algo not in classes:
        raise ConfigError(f"unknown algorithm {algo!r} (use one of {', '.join(classes)})")
    return classes[algo].load(p, device="cpu")


def config_of_model(model: Any, hidden: list[int]) -> Any:
    """The typed config that best describes an SB3 model's hyperparameters."""
    algo = sb3_algorithm(model)
    lr = model.learning_rate
    fields: dict[str, Any] = {
        "discount": float(model.gamma),
        "learning_rate": float(lr) if isinstance(lr, int | float) else 3e-4,
        "budget": max(1, int(model.num_timesteps)),
        "batch_size": int(model.batch_size),
        "buffer_size": int(model.buffer_size),
        "learning_starts": int(model.learning_starts),
        "net_arch": tuple(int(v) for v in hidden),
        "seed": int(model.seed) if model.seed is not None else 0,
    }
    if algo in ("sac", "td3", "ddpg"):
        fields["tau"] = float(model.tau)
    return _CONFIGS[algo](**fields)


def skill_from_sb3(
    model_or_path: Any,
    spec_text: str,
    world_id: str,
    eval_episodes: int = 0,
    replay_keep: int = 100_000,
) -> TrainedSkill:
    """A :class:`TrainedSkill` from an SB3 model trained on ``FSPAEnv(world, to_fspa(spec))``."""
    model = model_or_path
    if isinstance(model_or_path, str | os.PathLike):
        model = load_sb3_model(model_or_path)
    wid, signature, fspa = build_fspa(world_id, spec_text)
    n_q = int(fspa.encoding_dim)
    expected = int(signature.dim) + n_q
    got = model.observation_space.shape
    if got != (expected,):
        raise ConfigError(
            f"the model reads observations of shape {got}; FSPAEnv for {spec_text!r} on {wid} "
            f"gives ({expected},) = {signature.dim} world values + {n_q} automaton states"
        )
    config = config_of_model(model, critic_hidden(model))
    critic, actor, replay = sb3_parts(model, fspa, config, replay_keep)
    record = _export_record(model, wid, fspa, config, eval_episodes)
    obs_space, act_space, env = world_spaces(wid)
    env.close()
    return TrainedSkill(
        spec_text, wid, signature, fspa, critic, actor, replay, config, record, obs_space, act_space
    )


def _export_record(
    model: Any, world_id: str, fspa: Any, config: Any, eval_episodes: int
) -> TrainingRecord:
    rate, mean_ret = 0.0, 0.0
    if eval_episodes > 0:
        env = make_env(world_id, fspa, config, training=False)
        rate, mean_ret, _ = evaluate(model, env, eval_episodes, seed=12_345)
        env.close()
    return TrainingRecord(
        algorithm=config.algorithm,
        budget=config.budget,
        wall_time_s=0.0,
        eval_episodes=eval_episodes,
        eval_success_rate=rate,
        eval_mean_return=mean_ret,
        metrics={"exported": 1.0},
    )


def export_sb3(
    model_or_path: Any,
    spec_text: str,
    world_id: str,
    name: str,
    out_path: str | os.PathLike[str],
    version_label: str = "",
    eval_episodes: int = 0,
) -> str:
    """Write a bundle for an SB3 model (object or the user's own local ``.zip``) and its spec.

    Returns the sha256 of the bundle's canonical zip. See the module docstring on security.
    """
    skill = skill_from_sb3(model_or_path, spec_text, world_id, eval_episodes)
    digest = save_bundle(to_bundle(skill, name, version_label), out_path)
    logger.info("exported %s (%s) to %s", name, skill.algorithm, out_path)
    return str(digest)
