"""Run a downloaded composed policy with numpy and torch alone.

:func:`load_policy` reads a policy bundle (zip or directory) written by the registry, checks
every file against its sha256, and returns a :class:`ComposedPolicy` that tracks the product
automaton from observations itself::

    policy = load_policy("policy.zip")
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    while not policy.done:
        obs, *_ = env.step(policy.act(obs))

Nothing here imports the rest of skillbank's stack (no parser, database, web framework,
simulator or RL library); a test loads a bundle with those imports blocked.
"""

from skillbank.runtime.policy import (
    POLICY_SCHEMA_VERSION,
    ComposedPolicy,
    load_policy,
    policy_manifest,
)

__all__ = ["POLICY_SCHEMA_VERSION", "ComposedPolicy", "load_policy", "policy_manifest"]
