"""Settings of the registry, the API and the workers.

One :class:`Settings` object, read from the environment (prefix ``SKILLBANK_``) and passed
explicitly to whatever needs it (``create_app(settings)``, ``Registry.from_settings(settings)``);
there is deliberately no module-level instance, so that tests and embedding applications can
run several configurations side by side.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from skillbank import budget

MiB = 1024 * 1024


class Settings(BaseSettings):
    """Configuration of a skillbank registry process.

    Every field can be set by the environment variable ``SKILLBANK_<FIELD>``
    (e.g. ``SKILLBANK_DATABASE_URL``) or passed to the constructor.
    """

    model_config = SettingsConfigDict(env_prefix="SKILLBANK_", extra="ignore", frozen=True)

    database_url: str = Field(
        default="sqlite:///./skillbank.db",
        description="SQLAlchemy URL of the registry database (SQLite file or PostgreSQL).",
    )
    chunk_size: int = Field(
        default=4 * MiB,
        ge=64 * 1024,
        le=256 * MiB,
        description="Size in bytes of the chunks blobs are stored and streamed in.",
    )
    max_upload_bytes: int = Field(
        default=2048 * MiB,
        ge=1,
        description="Largest bundle upload accepted, in bytes.",
    )
    max_body_bytes: int = Field(
        default=1 * MiB,
        ge=1,
        description="Largest request body accepted by every route but the bundle upload, in bytes.",
    )
    max_zip_ratio: float = Field(
        default=200.0,
        gt=1.0,
        description="Largest compression ratio accepted for a zip entry (zip bomb guard).",
    )
    allow_anonymous_reads: bool = Field(
        default=True, description="Whether GET requests work without a token."
    )
    executor: Literal["local", "ray"] = Field(
        default="local", description="Where jobs run: in-process threads or a Ray cluster."
    )
    ray_address: str | None = Field(default=None, description="Address of the Ray cluster.")
    workers: int = Field(
        default=2,
        ge=0,
        description="Number of local job workers (more than one, so that a long job does not "
        "hold up the others).",
    )
    warm_up_seconds: float = Field(
        default=10.0,
        ge=0,
        description="At most this long at start, the server builds what its first requests "
        "would otherwise build (the routes' request and response models, the composition "
        "path's statements, the composition modules); a warm-up that fails or runs longer is "
        "logged and the server starts anyway; 0: none.",
    )
    work_max_automaton_states: int = Field(
        default=budget.MAX_AUTOMATON_STATES,
        ge=1,
        description="States one automaton may have when a spec is translated or read.",
    )
    work_max_product_states: int = Field(
        default=budget.MAX_PRODUCT_STATES,
        ge=1,
        description="States one product automaton may have; a composition whose skills' "
        "state counts multiply to more is refused (422) before it is queued.",
    )
    work_max_guard_work: int = Field(
        default=budget.MAX_GUARD_WORK,
        ge=1,
        description="Truth-table bits one automaton's guards may be minimised over (its "
        "edges and states times 2**predicates).",
    )
    admission_seconds: float | None = Field(
        default=budget.ADMISSION_SECONDS,
        gt=0,
        description="Deadline of the automaton work of one registration (422 past it).",
    )
    job_seconds: float | None = Field(
        default=budget.JOB_SECONDS,
        gt=0,
        description="Deadline of one job (it fails with the reason past it); unset: none.",
    )
    training_seconds: float | None = Field(
        default=budget.TRAINING_SECONDS,
        gt=0,
        description="Deadline of one attempt of a training job (it fails with the reason past "
        "it; other jobs have `job_seconds`); unset: none.",
    )
    max_training_steps: int = Field(
        default=budget.MAX_TRAINING_STEPS,
        ge=1,
        description="The largest budget (environment steps, updates or iterations) a training "
        "may ask for; a larger one is refused (422) before it is queued.",
    )
    checkpoint_steps: int = Field(
        default=budget.CHECKPOINT_STEPS,
        ge=0,
        description="Environment steps between two checkpoints of a training's state (its "
        "trainer's weights, optimiser, replay, counters, random states), saved at an episode "
        "boundary to the blob store; 0: none. Tabular Q-learning, DQN, SAC, TD3 and DDPG save "
        "them, and so do fine-tunings (SAC's during its SAC steps); value iteration does not.",
    )
    training_attempts: int = Field(
        default=budget.TRAINING_ATTEMPTS,
        ge=1,
        description="Attempts of a training run whose worker is lost (a killed process, a "
        "dead node), the first included; each resumes from the run's last checkpoint and has "
        "its own `training_seconds`.",
    )
    blob_gc_grace_seconds: int = Field(
        default=3600,
        ge=0,
        description="Unreachable blobs younger than this are kept by `db gc` (uploads in flight).",
    )
    max_header_bytes: int = Field(
        default=16 * 1024,
        ge=1024,
        description="Largest request head (request line and headers) accepted, in bytes.",
    )
    http_parser: Literal["auto", "httptools", "h11"] = Field(
        default="auto",
        description=(
            "HTTP parser of `skillbank serve`: httptools (C) or h11 (pure Python); auto: "
            "httptools when it is installed, else h11. Both answer alike."
        ),
    )
    temp_dir: str | None = Field(
        default=None,
        description=(
            "Directory of the registry's temporary files (uploads in flight); by default "
            "beside a SQLite database file (`skillbank.db` -> `skillbank.tmp/`), else under the "
            "system's temporary directory, named after the database URL."
        ),
    )
    sqlite_busy_timeout_ms: int = Field(
        default=30_000, ge=0, description="How long SQLite waits on a locked database."
    )
    host: str = Field(default="127.0.0.1", description="Address `skillbank serve` binds to.")
    port: int = Field(default=8000, ge=0, le=65535, description="Port `skillbank serve` uses.")

    def work_limits(self) -> budget.WorkLimits:
        """The bounds on the work of registrations and jobs."""
        return budget.WorkLimits(
            automaton_states=self.work_max_automaton_states,
            product_states=self.work_max_product_states,
            guard_work=self.work_max_guard_work,
            admission_seconds=self.admission_seconds,
            job_seconds=self.job_seconds,
            training_seconds=self.training_seconds,
            training_steps=self.max_training_steps,
            checkpoint_steps=self.checkpoint_steps,
            training_attempts=self.training_attempts,
        )
