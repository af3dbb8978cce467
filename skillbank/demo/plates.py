"""The thesis' robot case study (its section 6.6.2) from the zoo's skills, through the REST API.

No training: the zoo's ``traverse``, ``interrupt`` and ``reach_green`` (and their ``_joints``
versions, for the thesis' own joint-velocity control) are registered, composed zero-shot
(``traverse & interrupt`` by max and by average, ``traverse | interrupt``, and the three-skill
``traverse & interrupt & reach_green``), and every skill and composition is validated on seeded
episodes. ``--retrain`` trains the zoo anew first (``bench/train_zoo.sh``: long).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from skillbank.demo.case import CaseStudy, run_case
from skillbank.errors import ConfigError

EE = CaseStudy(
    world="skillbank/PlatesEE-v0",
    skills={"traverse": None, "interrupt": None, "reach_green": None},
    compositions=("traverse & interrupt", "traverse | interrupt"),
    methods=("max", "average"),
    extra=(("traverse & interrupt & reach_green", "max"),),
    validation_options={"n_envs": 25},
)
JOINTS = CaseStudy(
    world="skillbank/Plates-v0",
    skills={"traverse_joints": None, "interrupt_joints": None},
    compositions=("traverse_joints & interrupt_joints",),
    methods=("max",),
    validation_options={"n_envs": 25},
)
#: Minutes the zoo's training took on a 2-core machine (``bench/train_zoo.sh``).
RETRAIN_MINUTES = 95


def _draw(policy: bytes, title: str, path: Path) -> None:
    # matplotlib is a dev extra, imported to draw
    from skillbank.demo.plates_figures import save_paths_figure  # noqa: PLC0415

    save_paths_figure(policy, title, path)


def retrain() -> None:
    """Retrain the zoo (``bench/train_zoo.sh``, then ``build_zoo.py``); needs a source checkout."""
    script = Path(__file__).resolve().parents[2] / "bench" / "train_zoo.sh"
    if not script.exists():
        raise ConfigError(f"--retrain needs a source checkout ({script} is missing)")
    print(
        f"retraining the zoo with {script}: about {RETRAIN_MINUTES} minutes on 2 cores", flush=True
    )
    start = time.perf_counter()
    subprocess.run(["bash", str(script)], check=True)
    build = script.parent / "build_zoo.py"
    subprocess.run([sys.executable, str(build)], check=True)
    print(f"zoo retrained in {(time.perf_counter() - start) / 60:.0f} minutes", flush=True)


def run_plates(out_dir: str, episodes: int, retrain_zoo: bool = False) -> dict[str, Any]:
    """The robot demo on both plates worlds; returns the details written to results.json."""
    if retrain_zoo:
        retrain()
    return run_case([EE, JOINTS], Path(out_dir), episodes, _draw)
