"""The practice curriculum of section 5.3: low- to high-risk practice episodes until five successes in a row.

Risk here is clearance, so the levels of a 2-D task are

1. ``open`` — the task without its walls (the apertures are drawn as where the walls will be);
2. ``wide`` — the walls, with the agent's footprint halved (twice the clearance);
3. ``task`` — the task itself.

At each level the person demonstrates (no robot, no disturbance) until ``streak`` consecutive successes
(the thesis: "until sufficient success is achieved (e.g., 5 successes in a row)"); more than
``max_episodes`` episodes at one level stops the practice there (``passed = False``), with the person
told so. Every practice episode is recorded (``phase = "practice:<level>"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bdi_ppl.envs.layouts import Layout
from bdi_ppl.envs.rollout import run_episode
from bdi_ppl.envs.task import ClearanceTaskEnv
from bdi_ppl.loops.common import check_positive_int
from bdi_ppl.seeding import child_seed

__all__ = ["practice_levels", "run_practice", "PracticeLevel"]


@dataclass
class PracticeLevel:
    name: str
    episodes: int = 0
    successes: int = 0
    passed: bool = False


def practice_levels(layout: Layout) -> list[tuple[str, Layout]]:
    """The curriculum's layouts, lowest risk first."""
    w, h = layout.agent_size
    return [("open", layout.replace(walls=())), ("wide", layout.replace(agent_size=(0.5 * w, 0.5 * h))),
            ("task", layout)]


def run_practice(human: Any, layout: Layout, path: str | Path, rng: np.random.Generator, *, streak: int = 5,
                 max_episodes: int = 30, metadata: dict | None = None) -> list[PracticeLevel]:
    """Run the curriculum with ``human`` (a :class:`~bdi_ppl.teleop.human.HumanExpert`); the practice
    episodes are recorded to ``path``. Stops at the first level not passed within ``max_episodes``."""
    from bdi_ppl.teleop.recorder import Recorder

    check_positive_int("streak", streak)
    check_positive_int("max_episodes", max_episodes)
    out: list[PracticeLevel] = []
    recorder: Recorder | None = None
    for name, lay in practice_levels(layout):
        env = ClearanceTaskEnv(lay)
        if recorder is None:
            recorder = Recorder(env, human, path, metadata={"phase": "practice", **dict(metadata or {})})
        else:  # one recording across the levels
            recorder.env = env
        recorder.phase = f"practice:{name}"
        human.window.layout = lay
        level = PracticeLevel(name)
        out.append(level)
        run = 0
        while run < streak and level.episodes < max_episodes:
            demo, _ = run_episode(recorder, human, seed=child_seed(rng), noise="train")
            level.episodes += 1
            ok = bool(demo.success[0])
            level.successes += ok
            run = run + 1 if ok else 0
        level.passed = run >= streak
        if not level.passed:
            break
    human.window.layout = layout
    return out
