"""Each skill's own exact figures, kept by a digest of its content.

A composition on a world with a known model reports, beside the composed policy's figures,
each operand's own: its greedy policy's exact success and value on its own augmented MDP
against that MDP's optimum. They depend on the skill alone (its world, automaton, reward mode
and critic), the discount and the horizon, so they are computed once and kept
(:data:`SKILL_REPORTS`) under :func:`skill_digest`. A registration queues a job that computes
them at once (:func:`precompute_own_report`, run by :mod:`skillbank.workers.skill_exact_job`),
so that the first composition of a skill finds them; a composition that does not (the job
failed, has not run yet, or ran in another process) computes them itself.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from skillbank.compose.exact import exact_report
from skillbank.sim.models import world_model
from skillbank.skills.bundle import SkillBundle
from skillbank.skills.exact import augment, greedy_policy_of
from skillbank.skills.skill import TrainedSkill, skill_from_bundle

#: Critic kinds whose greedy policy is a table over cells and automaton states.
DISCRETE_CRITICS = frozenset({"tabular", "mlp_q"})


def skill_digest(bundle: SkillBundle) -> str:
    """A digest of what a skill's own exact figures depend on: its world, automaton, reward
    mode and critic (kind, architecture and every tensor's bytes)."""
    m = bundle.manifest
    digest = hashlib.sha256()
    head = [m.world_id, m.fspa, m.reward_mode, m.critic.kind, m.critic.arch]
    digest.update(json.dumps(head, sort_keys=True, default=str).encode())
    for name in sorted(bundle.critic):
        array = np.ascontiguousarray(bundle.critic[name])
        digest.update(f"\0{name}\0{array.dtype.str}\0{array.shape}\0".encode())
        digest.update(array.data)
    return digest.hexdigest()


ReportKey = tuple[str, float, int]


class SkillReports:
    """Each skill's own exact report by :func:`skill_digest`, discount and horizon (the same
    in every composition that uses the skill), the most recent ``size`` kept."""

    def __init__(self, size: int = 256) -> None:
        self.size = size
        self._reports: OrderedDict[ReportKey, dict[str, float]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: ReportKey, compute: Callable[[], dict[str, float]]) -> dict[str, float]:
        """The report kept under ``key``, or ``compute()``'s, kept from now on."""
        with self._lock:
            found = self._reports.get(key)
            if found is not None:
                self._reports.move_to_end(key)
                return dict(found)
        report = compute()  # outside the lock: two threads may both compute a new key
        with self._lock:
            self._reports[key] = report
            self._reports.move_to_end(key)
            while len(self._reports) > self.size:
                self._reports.popitem(last=False)
        return dict(report)

    def __len__(self) -> int:
        with self._lock:
            return len(self._reports)

    def __contains__(self, key: object) -> bool:
        with self._lock:
            return key in self._reports

    def clear(self) -> None:
        """Forget every report."""
        with self._lock:
            self._reports.clear()


SKILL_REPORTS = SkillReports()


def own_report(
    skill: TrainedSkill, digest: str, model: Any, discount: float, horizon: int
) -> dict[str, float]:
    """``skill``'s own exact report on ``model`` (kept, or computed and kept)."""

    def compute() -> dict[str, float]:
        aug = augment(model, skill.fspa, reward_mode=skill.reward_mode)
        policy = greedy_policy_of(skill.critic, aug.cell_obs, aug.n_q)
        return exact_report(policy, aug, discount, horizon).to_dict()

    return SKILL_REPORTS.get((digest, discount, horizon), compute)


def precompute_own_report(bundle: SkillBundle) -> dict[str, Any] | None:
    """The skill's own exact report as a composition with it asks for it (its discount, its
    world's horizon), computed now and kept; ``None`` when there is none to compute (a world
    without a model, or a critic without a greedy table)."""
    if bundle.manifest.critic.kind not in DISCRETE_CRITICS:
        return None
    model, horizon = world_model(bundle.manifest.world_id)
    if model is None:
        return None
    skill = skill_from_bundle(bundle)
    digest = skill_digest(bundle)
    report = own_report(skill, digest, model, skill.discount, horizon)
    return {"digest": digest, "discount": skill.discount, "horizon": horizon, "exact": report}
