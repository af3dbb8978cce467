"""Bounds on the work one request or one job may do: automaton sizes, guard work, time.

A registration and a job each run inside :func:`within`, which makes a :class:`WorkBudget` the
current one for the calling thread (a context variable). The code that does the work asks it
as it goes, without the budget being passed down every call:

* :func:`check_size` before a structure grows past a bound: the states one automaton
  translation explores (``automaton_states``), the states one product materialises
  (``product_states``), the truth-table bits one automaton's guards are minimised over
  (``guard_work``: its edges and states times ``2**atoms``, checked before minimising);
* :func:`check_time` in every loop whose length the input decides: past the deadline the work
  stops.

Either raises :class:`~skillbank.errors.WorkLimitError`, naming the bound and the setting
that raises it (``SKILLBANK_WORK_MAX_*``, ``SKILLBANK_ADMISSION_SECONDS``,
``SKILLBANK_JOB_SECONDS``, ``SKILLBANK_TRAINING_SECONDS`` for a training job): the API answers
422, a job fails with that reason. Outside any :func:`within` (a library user, a loaded
policy) nothing is bounded. ``training_steps`` bounds the budget a training job may ask for
(checked when it is submitted, ``SKILLBANK_MAX_TRAINING_STEPS``).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

from skillbank.errors import WorkLimitError

#: Defaults of :class:`WorkLimits` (and of the matching :class:`~skillbank.config.Settings`).
MAX_AUTOMATON_STATES = 4096
MAX_PRODUCT_STATES = 4096
MAX_GUARD_WORK = 1 << 22
ADMISSION_SECONDS = 20.0
JOB_SECONDS = 1800.0
#: A training job's own deadline (four hours) and the largest budget one may ask for.
TRAINING_SECONDS = 4 * 3600.0
MAX_TRAINING_STEPS = 1_000_000
#: Environment steps between two checkpoints of a training (``SKILLBANK_CHECKPOINT_STEPS``).
CHECKPOINT_STEPS = 20_000
#: Attempts of a training run whose worker is lost (``SKILLBANK_TRAINING_ATTEMPTS``).
TRAINING_ATTEMPTS = 3

_SETTINGS = {
    "automaton_states": "SKILLBANK_WORK_MAX_AUTOMATON_STATES",
    "product_states": "SKILLBANK_WORK_MAX_PRODUCT_STATES",
    "guard_work": "SKILLBANK_WORK_MAX_GUARD_WORK",
}
_WHAT = {
    "automaton_states": "states of one automaton",
    "product_states": "states of one product automaton",
    "guard_work": "truth-table bits of one automaton's guards (edges and states x 2**atoms)",
}


@dataclass(frozen=True)
class WorkLimits:
    """:param automaton_states: states one automaton may have (translated or read).
    :param product_states: states one product automaton may have; a composition whose
        operands' state counts multiply to more is refused before it is queued.
    :param guard_work: truth-table bits one automaton's guards may be minimised over.
    :param admission_seconds: wall-clock bound of the automaton work of one registration.
    :param job_seconds: wall-clock bound of one job (None: unbounded).
    :param training_seconds: wall-clock bound of one training job's attempt (None: unbounded).
    :param training_steps: the largest step budget a training may ask for.
    :param checkpoint_steps: environment steps between two checkpoints of a training's
        state (0: none).
    :param training_attempts: attempts a training run makes when its worker is lost
        (resuming from its checkpoint), the first included.
    """

    automaton_states: int = MAX_AUTOMATON_STATES
    product_states: int = MAX_PRODUCT_STATES
    guard_work: int = MAX_GUARD_WORK
    admission_seconds: float | None = ADMISSION_SECONDS
    job_seconds: float | None = JOB_SECONDS
    training_seconds: float | None = TRAINING_SECONDS
    training_steps: int = MAX_TRAINING_STEPS
    checkpoint_steps: int = CHECKPOINT_STEPS
    training_attempts: int = TRAINING_ATTEMPTS

    def size_limit(self, resource: str) -> int:
        """The bound of ``automaton_states``, ``product_states`` or ``guard_work``."""
        limit: int = getattr(self, resource)
        return limit


class WorkBudget:
    """The limits of one unit of work (a registration, a job) and its deadline."""

    def __init__(self, limits: WorkLimits, seconds: float | None, what: str, setting: str) -> None:
        self.limits = limits
        self.seconds = seconds
        self.what = what
        self.setting = setting
        self.deadline = None if seconds is None else time.monotonic() + seconds

    def check_size(self, resource: str, size: int) -> None:
        """Refuse ``size`` of ``resource`` beyond its limit."""
        limit = self.limits.size_limit(resource)
        if size > limit:
            raise WorkLimitError(
                f"{self.what} exceeds a work limit: at least {size} {_WHAT[resource]}, at most "
                f"{limit} are allowed (setting {_SETTINGS[resource]})",
                resource=resource,
                size=size,
                limit=limit,
                setting=_SETTINGS[resource],
            )

    def check_time(self) -> None:
        """Refuse to go on past the deadline."""
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise WorkLimitError(
                f"{self.what} ran past its deadline of {self.seconds:g} s (setting {self.setting})",
                resource="seconds",
                limit=self.seconds,
                setting=self.setting,
            )


_current: ContextVar[WorkBudget | None] = ContextVar("skillbank_work_budget", default=None)


@contextmanager
def within(
    limits: WorkLimits, seconds: float | None, what: str, setting: str
) -> Iterator[WorkBudget]:
    """Make a budget of ``limits`` with a deadline ``seconds`` from now the current one."""
    budget = WorkBudget(limits, seconds, what, setting)
    token = _current.set(budget)
    try:
        yield budget
    finally:
        _current.reset(token)


def current() -> WorkBudget | None:
    """The budget of the work in progress in this thread, if any."""
    return _current.get()


def check_size(resource: str, size: int) -> None:
    """:meth:`WorkBudget.check_size` of the current budget (nothing outside one)."""
    budget = _current.get()
    if budget is not None:
        budget.check_size(resource, size)


def check_time() -> None:
    """:meth:`WorkBudget.check_time` of the current budget (nothing outside one)."""
    budget = _current.get()
    if budget is not None:
        budget.check_time()
