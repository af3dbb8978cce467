"""SB3's SAC with the same gradient step computed with less work (``SACConfig.update="lean"``).

A plates training step is almost all SB3's gradient step (``bench/train_speed.py``). The update
here is SB3's ``SAC.train`` loss for loss, in the same order and with the same random draws,
less three kinds of work that do not change what it computes:

* the actor's loss is differentiated with respect to the actor's parameters only
  (``torch.autograd.grad``); SB3's ``backward`` also fills the critics' weight gradients,
  which the next critic step throws away;
* the target networks' Polyak average is one ``torch._foreach_*`` call per operation over all
  tensors instead of a Python loop over them (the same ``mul_`` then ``add_``);
* the actor's and critics' Adam run fused (``fused=True``): one kernel per step over all
  tensors instead of a dozen per tensor. This is the one change of arithmetic: the fused kernel
  computes Adam's formula in another order, so the weights differ from SB3's by rounding.

With ``fused=False`` the update is bit for bit SB3's (``tests/skills/test_sb3_sac.py``); the
learning curves of both are compared in ``bench/train_plates.py`` runs (``--update sb3``).

``bf16=True`` (``SACConfig.update="lean_bf16"``) also runs the hidden layers' matrix products
of every network in bfloat16 (``torch.autocast``; weights, gradients, Adam and the output
layers stay float32), which CPUs with bfloat16 matrix units (AMX) compute several times faster;
subnormal floats are flushed to zero during the update (the bfloat16 gradients produce them,
and fused Adam slows down tenfold on them), in the calling thread (torch's intra-op threads
keep their own setting).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import LOG_STD_MAX, LOG_STD_MIN
from torch import nn
from torch.nn import functional

from skillbank.errors import ConfigError


def _trunk(layers: nn.Sequential, x: torch.Tensor, head: bool) -> torch.Tensor:
    """``layers(x)`` with the hidden layers in bfloat16 and the output layer (``head``: the
    last module) in float32; the result is float32."""
    modules = list(layers)
    hidden, last = (modules[:-1], modules[-1]) if head else (modules, None)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        for module in hidden:
            x = module(x)
    x = x.float()
    return last(x) if last is not None else x


def _bf16_log_prob(actor: Any, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """SB3's ``Actor.action_log_prob`` with its hidden layers in bfloat16."""
    features = actor.extract_features(obs, actor.features_extractor)
    latent = _trunk(actor.latent_pi, features, head=False)
    log_std = torch.clamp(actor.log_std(latent), LOG_STD_MIN, LOG_STD_MAX)
    actions, log_prob = actor.action_dist.log_prob_from_params(actor.mu(latent), log_std)
    return actions, log_prob


def _bf16_q(critic: Any, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """SB3's ``ContinuousCritic.forward`` (no shared extractor) with bfloat16 hidden layers."""
    features = critic.extract_features(obs, critic.features_extractor)
    x = torch.cat([features, actions], dim=1)
    return tuple(_trunk(q_net, x, head=True) for q_net in critic.q_networks)


class LeanSAC(SAC):
    """:class:`stable_baselines3.SAC` with the update of the module docstring.

    :param fused: fused Adam for the actor and the critics (``False``: SB3's own Adam, and the
        update equals SB3's bit for bit).
    :param bf16: hidden layers in bfloat16 during the update (see the module docstring).
    """

    def __init__(self, *args: Any, fused: bool = True, bf16: bool = False, **kwargs: Any) -> None:
        if bf16 and kwargs.get("use_sde"):
            raise ConfigError("the bfloat16 update has no gSDE path (use use_sde=False)")
        self.bf16 = bf16
        #: an extra term of the actor's loss, given the batch's observations (e.g. a pull
        #: towards a warm start's actor); None for none
        self.actor_anchor: Callable[[torch.Tensor], torch.Tensor] | None = None
        #: when True the update trains the critics (and the temperature) only
        self.actor_frozen = False
        if fused:
            policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
            optimizer_kwargs = dict(policy_kwargs.get("optimizer_kwargs") or {})
            optimizer_kwargs["fused"] = True
            policy_kwargs["optimizer_kwargs"] = optimizer_kwargs
            kwargs["policy_kwargs"] = policy_kwargs
        super().__init__(*args, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3's SAC update, ``gradient_steps`` times (see the module docstring)."""
        if not self.bf16:
            self._train(gradient_steps, batch_size)
            return
        torch.set_flush_denormal(True)
        try:
            self._train(gradient_steps, batch_size)
        finally:
            torch.set_flush_denormal(False)

    def _log_prob(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.bf16:
            return _bf16_log_prob(self.actor, obs)
        actions, log_prob = self.actor.action_log_prob(obs)
        return actions, log_prob

    def _q(self, critic: Any, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        if self.bf16:
            return _bf16_q(critic, obs, actions)
        values: tuple[torch.Tensor, ...] = critic(obs, actions)
        return values

    def _train(self, gradient_steps: int, batch_size: int) -> None:
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        actor_params = [p for p in self.actor.parameters() if p.requires_grad]
        online: list[torch.Tensor] = list(self.critic.parameters())
        target: list[torch.Tensor] = list(self.critic_target.parameters())
        buffer = self.replay_buffer
        assert buffer is not None
        logged: dict[str, list[torch.Tensor]] = {
            "ent": [],
            "ent_loss": [],
            "actor": [],
            "critic": [],
        }
        for gradient_step in range(gradient_steps):
            data = buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = data.discounts if data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()
            actions_pi, log_prob = self._log_prob(data.observations)
            log_prob = log_prob.reshape(-1, 1)
            ent_coef = self._entropy_step(log_prob, logged)
            with torch.no_grad():
                next_actions, next_log_prob = self._log_prob(data.next_observations)
                next_q = torch.cat(
                    self._q(self.critic_target, data.next_observations, next_actions), dim=1
                )
                next_q, _ = torch.min(next_q, dim=1, keepdim=True)
                next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
                target_q = data.rewards + (1 - data.dones) * discounts * next_q
            current_q = self._q(self.critic, data.observations, data.actions)
            critic_loss = 0.5 * sum(functional.mse_loss(q, target_q) for q in current_q)
            assert isinstance(critic_loss, torch.Tensor)
            logged["critic"].append(critic_loss.detach())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()  # type: ignore[no-untyped-call]
            self.critic.optimizer.step()
            q_pi = torch.cat(self._q(self.critic, data.observations, actions_pi), dim=1)
            min_q_pi, _ = torch.min(q_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_q_pi).mean()
            if self.actor_anchor is not None:
                actor_loss = actor_loss + self.actor_anchor(data.observations)
            logged["actor"].append(actor_loss.detach())
            if not self.actor_frozen:
                grads = torch.autograd.grad(actor_loss, actor_params)
                for param, grad in zip(actor_params, grads, strict=True):
                    param.grad = grad
                self.actor.optimizer.step()
            if gradient_step % self.target_update_interval == 0:
                with torch.no_grad():
                    torch._foreach_mul_(target, 1.0 - self.tau)
                    torch._foreach_add_(target, online, alpha=self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self._n_updates += gradient_steps
        self._record(logged)

    def _entropy_step(
        self, log_prob: torch.Tensor, logged: dict[str, list[torch.Tensor]]
    ) -> torch.Tensor:
        """The entropy coefficient of this step, tuned first when it is learned (as SB3)."""
        if self.ent_coef_optimizer is None or self.log_ent_coef is None:
            coef: torch.Tensor = self.ent_coef_tensor
            logged["ent"].append(coef.detach())
            return coef
        coef = torch.exp(self.log_ent_coef.detach())
        assert isinstance(self.target_entropy, float)
        loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
        logged["ent_loss"].append(loss.detach())
        logged["ent"].append(coef)
        self.ent_coef_optimizer.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        self.ent_coef_optimizer.step()
        return coef

    def _record(self, logged: dict[str, list[torch.Tensor]]) -> None:
        """SB3's training figures (means over the gradient steps), read once per call."""

        def mean(values: list[torch.Tensor]) -> float:
            return float(np.mean([v.item() for v in values]))

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", mean(logged["ent"]))
        self.logger.record("train/actor_loss", mean(logged["actor"]))
        self.logger.record("train/critic_loss", mean(logged["critic"]))
        if logged["ent_loss"]:
            self.logger.record("train/ent_coef_loss", mean(logged["ent_loss"]))
