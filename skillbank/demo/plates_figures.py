"""Pictures of robot policies: end-effector paths of a few seeded episodes, seen from above.

Each panel is one episode: the plates (red, green, blue discs of the reach radius), the sight box
(dashed), the hand's positions while in sight (grey), the end effector's path coloured by time,
and whether the episode satisfied the formula.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import skillbank.sim  # noqa: F401  (registers the worlds)
from skillbank.runtime import load_policy
from skillbank.sim.signatures import PLATES_FIELDS, REACH, SIGHT_HIGH, SIGHT_LOW

_PLATES = {"p_r": "tab:red", "p_g": "tab:green", "p_b": "tab:blue"}


def _episode(policy: Any, env: Any, seed: int) -> tuple[np.ndarray[Any, Any], bool]:
    obs, _ = env.reset(seed=seed)
    policy.reset(obs)
    states = [obs]
    done = False
    while not done and not policy.done:
        obs, _, terminated, truncated, _ = env.step(policy.act(obs))
        states.append(obs)
        done = terminated or truncated
    return np.array(states), bool(policy.satisfied)


def save_paths_figure(
    policy_zip: bytes, title: str, path: Path, seeds: tuple[int, ...] = (0, 1, 2, 3)
) -> None:
    """Save a figure of the policy's end-effector path on each seed, to ``path``.

    One panel per seed: the plates (reach discs), the hand's sight box and the hand while in
    sight, and the path coloured by time, titled with whether the episode satisfied the task.
    """
    # matplotlib is a dev extra, imported to draw
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    from matplotlib.patches import Circle, Rectangle  # noqa: PLC0415

    policy = load_policy(policy_zip)
    env = gym.make(policy.manifest["world_id"])
    fig, axes = plt.subplots(1, len(seeds), figsize=(3.2 * len(seeds), 3.4))
    for ax, seed in zip(np.atleast_1d(axes), seeds, strict=True):
        states, ok = _episode(policy, env, seed)
        for name, colour in _PLATES.items():
            start, _ = PLATES_FIELDS[name]
            x, y = states[0, start], states[0, start + 1]
            ax.add_patch(Circle((x, y), REACH, color=colour, alpha=0.6))
        box = Rectangle(
            (SIGHT_LOW[0], SIGHT_LOW[1]),
            SIGHT_HIGH[0] - SIGHT_LOW[0],
            SIGHT_HIGH[1] - SIGHT_LOW[1],
            fill=False,
            linestyle="--",
            color="grey",
        )
        ax.add_patch(box)
        h0, _ = PLATES_FIELDS["p_h"]
        hand = states[:, h0 : h0 + 3]
        seen = np.all((hand > SIGHT_LOW) & (hand < SIGHT_HIGH), axis=1)
        if seen.any():
            ax.scatter(hand[seen, 0], hand[seen, 1], s=6, color="grey", label="hand")
        e0, _ = PLATES_FIELDS["p_ee"]
        ee = states[:, e0 : e0 + 2]
        ax.scatter(ee[:, 0], ee[:, 1], c=np.arange(len(ee)), cmap="viridis", s=5)
        ax.plot(ee[:, 0], ee[:, 1], linewidth=0.6, color="black", alpha=0.5)
        ax.set_title(
            f"seed {seed}: {'satisfied' if ok else 'failed'} ({len(ee) - 1} steps)", fontsize=8
        )
        ax.set_aspect("equal")
        ax.set_xlim(0.1, 0.9)
        ax.set_ylim(-0.45, 0.45)
        ax.tick_params(labelsize=6)
    env.close()
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
