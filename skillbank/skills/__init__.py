"""skillbank.skills: training on the FSPA-augmented MDP, critics and actors, the skill bundle.

Modules (imported on demand, so that reading a bundle never loads torch):

* ``critics`` / ``actors``: ``Critic`` protocol (``q_values(obs, q, actions=None)``),
  ``TabularCritic``, ``MLPQCritic``, ``TwinQCritic``, ``critic_from_arrays``; deterministic and
  Gaussian actors, ``actor_from_arrays``. Plain torch, rebuilt from arrays and a description.
* ``config``: one frozen config per trainer (``TabularQConfig``, ``ValueIterationConfig``,
  ``DQNConfig``, ``SACConfig``, ``TD3Config``, ``DDPGConfig``), ``config_from_dict``.
* ``exact``: value iteration and exact success probabilities on a known model.
* ``tabular``: vectorised tabular Q-learning; ``sb3``: Stable-Baselines3 trainers;
  ``sb3_weights``: weight extraction from SB3 models.
* ``skill``: ``TrainedSkill``, ``train_skill``, ``to_bundle``, ``skill_from_bundle``;
  ``export``: ``export_sb3`` for users' own SB3 models.
* ``bundle``: the on-disk format (``save_bundle``, ``load_bundle``).
"""
