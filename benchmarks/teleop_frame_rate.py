"""The teleoperation window's frame rate and idle CPU, measured as a person would see them.

    DISPLAY=:1 .venv/bin/python benchmarks/teleop_frame_rate.py --task ur5e_shaft_reach     # a real X server
    xvfb-run -a .venv/bin/python benchmarks/teleop_frame_rate.py --task aperture --steps 200
    SDL_VIDEODRIVER=dummy .venv/bin/python benchmarks/teleop_frame_rate.py                   # no display at all

Opens the task's window (``open_task_window``, the defaults of ``bdi-ppl teleop``) and a
:class:`~bdi_ppl.teleop.human.HumanExpert` paced at ``--fps`` (20, the tasks' control rate), driven by the
scripted person (the task's expert posting gamepad events — mouse events on a 2-D task) through the
``Recorder``, for ``--steps`` steps (new episodes as needed). Reports steps per second (steps over the wall
time between the first and the last step), the median and 95th percentile of the step period, and the time
a step spends drawing the window (``window.draw``) and stepping the env. Then the idle loop: the person does
nothing for ``--idle`` seconds while the window waits for input; reports the process's CPU time over that wall
time (``time.process_time``, all threads) as a percentage of one core.

The machine may be shared: the numbers include whatever else runs on it (say so when quoting them).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="ur5e_shaft_reach")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--fps", type=float, default=20.0)
    p.add_argument("--idle", type=float, default=10.0, help="seconds of the idle measurement")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    from bdi_ppl.envs import make_task
    from bdi_ppl.teleop.inputs import TeleopAborted
    from bdi_ppl.teleop.recorder import Recorder
    from bdi_ppl.teleop.session import _check_task, _input_kind, _person, open_task_window

    spec = _check_task(args.task)
    env = make_task(args.task)
    kind, _ = _input_kind(spec, "scripted")
    window = open_task_window(env, input_kind="keyboard" if kind == "mouse" else kind)
    draw_s: list[float] = []
    inner_draw = window.draw

    def timed_draw(frame):
        t = time.perf_counter()
        inner_draw(frame)
        draw_s.append(time.perf_counter() - t)

    window.draw = timed_draw
    try:
        human = _person(env, window, kind, True, np.random.default_rng(args.seed), fps=args.fps,
                        demonstrator="benchmark", result_hold_s=0.0)
        with tempfile.TemporaryDirectory() as tmp:
            rec = Recorder(env, human, Path(tmp) / "bench.npz")
            times, env_s, seed = [], [], args.seed
            while len(times) < args.steps:
                s, _ = rec.reset(seed=seed)
                human.reset(s)
                seed += 1
                done = False
                while not done and len(times) < args.steps:
                    a = human.act(s)
                    times.append(time.perf_counter())
                    t = time.perf_counter()
                    s, _, term, trunc, _ = rec.step(a)
                    env_s.append(time.perf_counter() - t)
                    done = term or trunc
            period = np.diff(times)
            out = {"steps": len(times), "steps_per_s": (len(times) - 1) / (times[-1] - times[0]),
                   "median_period_ms": 1e3 * float(np.median(period)),
                   "p95_period_ms": 1e3 * float(np.percentile(period, 95)),
                   "draw_ms_per_frame": 1e3 * float(np.mean(draw_s)), "env_step_ms": 1e3 * float(np.mean(env_s))}
            # idle: no scripted person, nobody presses anything; act waits until the idle timeout
            human.inputs.before_poll = None
            human.idle_timeout_s = args.idle
            s, _ = rec.reset(seed=seed)
            human.reset(s)
            draws0 = len(draw_s)
            wall, cpu = time.perf_counter(), time.process_time()
            try:
                human.act(s)
            except TeleopAborted:
                pass
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            out.update(idle_cpu_percent=100 * cpu / wall, idle_draws_per_s=(len(draw_s) - draws0) / wall)
    finally:
        window.close()
        env.close()
    driver = os.environ.get("SDL_VIDEODRIVER") or f"x11 DISPLAY={os.environ.get('DISPLAY')}"
    print(f"{args.task} ({driver}, fps {args.fps:g}): {out['steps']} steps at {out['steps_per_s']:.1f} steps/s "
          f"(median period {out['median_period_ms']:.1f} ms, p95 {out['p95_period_ms']:.1f} ms; draw "
          f"{out['draw_ms_per_frame']:.1f} ms a frame, env step {out['env_step_ms']:.1f} ms); idle: "
          f"{out['idle_cpu_percent']:.1f} % of a core, {out['idle_draws_per_s']:.1f} frames/s over {args.idle:g} s")
    return out


if __name__ == "__main__":
    main()
