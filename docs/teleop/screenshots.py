"""Regenerate the teleoperation screenshots of ``docs/teleop.md`` (the PNGs beside this file).

    xvfb-run -a -s "-screen 0 1280x1024x24" .venv/bin/python docs/teleop/screenshots.py

Drives the real windows (``open_task_window``, the defaults of ``bdi-ppl teleop``) with the scripted person
(the task's expert posting mouse events on the 2-D task, gamepad events on the UR5e task) through one
on-policy hand-over episode — the robot (the same expert, as a stand-in for a fitted policy) runs for the
first steps, asks for the person, and takes over again — then a refit notice, and one demonstration under an
injected disturbance. Each PNG is the window's frame at that moment.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent


def episode(task: str, out: Path, prefix: str, shots: dict[str, tuple[int, str]], *, seed: int = 0,
            handover: tuple[int, int] | None = (8, 30), steps: int = 60, noise: float = 0.0) -> None:
    """One episode of ``task``; ``shots``: file name -> (step, what must hold) to save the window then."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.registry import make_expert
    from bdi_ppl.envs.wrappers import DisturbanceInjection
    from bdi_ppl.teleop.human import HandoverGate
    from bdi_ppl.teleop.recorder import Recorder
    from bdi_ppl.teleop.session import _check_task, _input_kind, _person, open_task_window
    from bdi_ppl.teleop.velocity import velocity_mapping

    spec = _check_task(task)
    env = make_task(task)
    kind, _ = _input_kind(spec, "scripted")
    window = open_task_window(env, input_kind="keyboard" if kind == "mouse" else kind)
    try:
        human = _person(env, window, kind, True, np.random.default_rng(seed), fps=None, demonstrator="docs",
                        show_noise=noise > 0)
        from bdi_ppl.envs.experts import WaypointExpert

        rng = np.random.default_rng(seed + 1)
        robot = WaypointExpert(env.unwrapped.layout, rng) if spec.layout else make_expert(env, rng)
        count = [0]
        if handover is not None:
            lo, hi = handover
            gate = HandoverGate(lambda s: lo <= count[0] < hi, human)
            gate.reset()
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            rec = Recorder(env, human, Path(tmp) / "shots.npz")
            stepper = rec if noise == 0 else DisturbanceInjection(
                rec, (noise * np.asarray(velocity_mapping(env).scale)) ** 2, np.random.default_rng(seed))
            s, _ = stepper.reset(seed=seed)
            human.reset(s)
            robot.reset(s)
            for t in range(steps):
                a_h = human.act(s)
                a_r = robot.act(s)
                s, _, term, trunc, _ = stepper.step(a_h if human.last.expert else a_r)
                count[0] += 1
                for name, (when, mode) in shots.items():
                    if when == t:
                        assert human.mode == mode, (name, human.mode)
                        window.screenshot(out / f"{prefix}_{name}.png")
                if term or trunc:
                    if "end" in shots:
                        window.screenshot(out / f"{prefix}_end.png")
                    break
            if "fitting" in shots:
                human.fit(time.sleep, 1.2)  # the refit's notice stays on screen until the next frame
                window.screenshot(out / f"{prefix}_fitting.png")
    finally:
        window.close()
        env.close()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=HERE)
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    # 2-D: auto (robot running), the hand-over (red border, notice), the person driving, the take-over,
    # the episode's result, the refit notice
    episode("aperture", args.out, "2d", {"auto": (4, "auto"), "handover": (8, "expert"),
                                         "expert": (26, "expert"), "takeover": (30, "auto"),
                                         "end": (-1, ""), "fitting": (-1, "")}, steps=200)
    episode("aperture", args.out, "2d", {"demonstrate": (40, "demonstrate")}, handover=None, noise=0.3)
    episode("ur5e_shaft_reach", args.out, "arm", {"handover": (8, "expert"), "takeover": (30, "auto")},
            steps=40)
    episode("ur5e_shaft_reach", args.out, "arm", {"demonstrate": (45, "demonstrate")}, handover=None,
            noise=0.3, steps=50)
    for f in sorted(args.out.glob("*.png")):
        print(f)


if __name__ == "__main__":
    main()
