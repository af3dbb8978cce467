"""skillbank.workers: job execution, in-process (default) or on Ray, behind one interface.

* :class:`Executor`, :class:`LocalExecutor` (threads), ``RayExecutor`` (in
  :mod:`skillbank.workers.ray_executor`; imports Ray only when used), :func:`make_executor`.
* :func:`run_job` runs one claimed job (heartbeats, failure handling); :func:`recover_jobs`
  fails the jobs of workers that are gone.
* Job kinds: ``composition`` (:mod:`skillbank.workers.composition_job`), ``validation``
  (:mod:`skillbank.workers.validation_job`) and ``training``
  (:mod:`skillbank.workers.training_job`); :class:`Handler` for others.
* :func:`submit_composition` / :func:`submit_validation`: what the API calls (enqueue only).
"""

from skillbank.workers.executor import Executor, LocalExecutor, Timing, make_executor
from skillbank.workers.handlers import Handler, JobAborted, JobContext, default_handlers
from skillbank.workers.identity import ProcessIdentity
from skillbank.workers.runner import describe_error, recover_jobs, run_job

__all__ = [
    "Executor",
    "Handler",
    "JobAborted",
    "JobContext",
    "LocalExecutor",
    "ProcessIdentity",
    "Timing",
    "default_handlers",
    "describe_error",
    "make_executor",
    "recover_jobs",
    "run_job",
]
