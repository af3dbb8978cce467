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
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional


class LeanSAC(SAC):
    """:class:`stable_baselines3.SAC` with the update of the module docstring.

    :param fused: fused Adam for the actor and the critics (``False``: SB3's own Adam, and the
        update equals SB3's bit for bit).
    """

    def __init__(self, *args: Any, fused: bool = True, **kwargs: Any) -> None:
        if fused:
            policy_kwargs = dict(kwargs.pop("policy_kwargs", None) or {})
            optimizer_kwargs = dict(policy_kwargs.get("optimizer_kwargs") or {})
            optimizer_kwargs["fused"] = True
            policy_kwargs["optimizer_kwargs"] = optimizer_kwargs
            kwargs["policy_kwargs"] = policy_kwargs
        super().__init__(*args, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3's SAC update, ``gradient_steps`` times (see the module docstring)."""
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
            actions_pi, log_prob = self.actor.action_log_prob(data.observations)
            log_prob = log_prob.reshape(-1, 1)
            ent_coef = self._entropy_step(log_prob, logged)
            with torch.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(data.next_observations)
                next_q = torch.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q, _ = torch.min(next_q, dim=1, keepdim=True)
                next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
                target_q = data.rewards + (1 - data.dones) * discounts * next_q
            current_q = self.critic(data.observations, data.actions)
            critic_loss = 0.5 * sum(functional.mse_loss(q, target_q) for q in current_q)
            assert isinstance(critic_loss, torch.Tensor)
            logged["critic"].append(critic_loss.detach())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()  # type: ignore[no-untyped-call]
            self.critic.optimizer.step()
            q_pi = torch.cat(self.critic(data.observations, actions_pi), dim=1)
            min_q_pi, _ = torch.min(q_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_q_pi).mean()
            logged["actor"].append(actor_loss.detach())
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
