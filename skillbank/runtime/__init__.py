"""Run a downloaded composed policy with numpy and torch, or numpy and onnxruntime.

:func:`load_policy` reads a policy bundle (zip or directory) written by the registry, checks
every file against its sha256, and returns a :class:`ComposedPolicy` that tracks the product
automaton from observations itself::

    policy = load_policy("policy.zip")
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    while not policy.done:
        obs, *_ = env.step(policy.act(obs))

:func:`skillbank.runtime.onnx.load_onnx_policy` does the same with the networks exported as
ONNX graphs (``skillbank policy export ID --format onnx``), without torch.

Nothing here imports the rest of skillbank's stack (no parser, database, web framework,
simulator or RL library); tests load a bundle with those imports blocked, and the ONNX
runner with torch blocked too. The torch policy's names are imported on first use, so that
importing :mod:`skillbank.runtime.onnx` does not import torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from skillbank.runtime.files import POLICY_SCHEMA_VERSION

if TYPE_CHECKING:
    from skillbank.runtime.policy import ComposedPolicy, load_policy, policy_manifest

__all__ = ["POLICY_SCHEMA_VERSION", "ComposedPolicy", "load_policy", "policy_manifest"]
_TORCH_NAMES = ("ComposedPolicy", "load_policy", "policy_manifest")


def __getattr__(name: str) -> Any:
    if name in _TORCH_NAMES:
        from skillbank.runtime import policy  # noqa: PLC0415 (torch, on first use)

        return getattr(policy, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
