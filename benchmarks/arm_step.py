"""Cost of one UR5e control step (DLS controller + 25 physics substeps of 2 ms + contact checks), and the
controller's tracking of constant tool velocities.

    nice -n 10 .venv/bin/python benchmarks/arm_step.py                 # 2,000 steps, then the tracking table
    .venv/bin/python benchmarks/arm_step.py --steps 5000 --no-tracking

Timed: ``ArmEnv.step`` on the bare arm plus one box obstacle (the floor counts as an obstacle; the contact
check runs after every substep), once more with a free cube resting on the floor (so MuJoCo has contacts,
and the check has work, at every substep), driven by random tool velocities (uniform in ±0.2 m/s, a new one every
20 steps; an episode is reset when it ends, resets are not timed); single thread (MuJoCo's default; BLAS
limited to one thread). And one task: ``ur5e_shaft_insertion``'s ``step`` (the held shaft in the L base's
scene, its "reverse" contact reaction) driven by its expert's actions (the expert not timed). Reported: mean
and 95th percentile (ms) of the per-step wall time, and the mean per-step thread CPU time (``time.thread_time``:
what the step costs when other processes share the cores, since waiting for a core is not counted). The raw part
(controller + ``mj_step(nstep=25)`` + ``mj_forward``, no Gymnasium wrapper, no contact check) is timed too.

Tracking (``--tracking``, default on): from the home pose, a constant velocity for ``steps`` control steps in
each of 10 directions (±x, ±y, ±z, 4 random): the largest distance (mm) of the tcp from the ideal line
``x0 + v t``, the direction error (degrees) of the displacement after the 5-step start transient, the
speed error (%) and the orientation drift (mrad).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402


def _summary(times: np.ndarray, cpu: np.ndarray) -> dict:
    """Per-step wall time (mean, 95th percentile) and thread CPU time (mean), ms."""
    return {"mean_ms": 1e3 * times.mean(), "p95_ms": 1e3 * np.percentile(times, 95), "cpu_ms": 1e3 * cpu.mean(),
            "n": len(times)}


def _bench_env(steps: int, seed: int, resting_object: bool) -> dict:
    import mujoco

    from bdi_ppl.envs.arm import ArmEnv, add_box_obstacle

    class _Bench(ArmEnv):
        def build_scene(self, spec) -> None:
            add_box_obstacle(spec, "box", [-0.45, -0.45, 0.15], [0.05, 0.05, 0.15])
            if resting_object:  # a free cube on the floor: contacts exist at every substep
                body = spec.worldbody.add_body()
                body.name, body.pos = "cube", [-0.3, 0.3, 0.02]
                body.add_freejoint()
                g = body.add_geom()
                g.type, g.size, g.mass = mujoco.mjtGeom.mjGEOM_BOX, [0.02, 0.02, 0.02], 0.1

    env = _Bench(max_steps=200, start_noise={"train": 0.05})
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    times, cpu = np.empty(steps), np.empty(steps)
    a = rng.uniform(-0.2, 0.2, 3)
    for k in range(steps):
        if k % 20 == 0:
            a = rng.uniform(-0.2, 0.2, 3)
        t0, c0 = time.perf_counter(), time.thread_time()
        _, _, term, trunc, _ = env.step(a)
        times[k], cpu[k] = time.perf_counter() - t0, time.thread_time() - c0
        if term or trunc:
            env.reset()
    return _summary(times, cpu)


def _bench_task(name: str, steps: int, seed: int) -> dict:
    """``step`` of a registered UR5e task driven by its expert (the expert's own time is not timed); an episode is
    reset when it ends (not timed). Also ``physics_share``: the fraction of the steps' wall time spent inside
    MuJoCo's ``mj_step`` (its own ``mjTIMER_STEP``, read before every reset, which clears it)."""
    import mujoco

    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert

    env = make_task(name)
    data = env.unwrapped.data
    expert = make_expert(env, np.random.default_rng(seed))
    mujoco.set_mjcb_time(time.perf_counter)  # MuJoCo's stage timers run only with a time callback
    try:
        obs, _ = env.reset(seed=seed, options={"noise": "test"})
        expert.reset(obs)
        times, cpu, physics = np.empty(steps), np.empty(steps), 0.0
        for k in range(steps):
            a = expert.act(obs)
            t0, c0 = time.perf_counter(), time.thread_time()
            obs, _, term, trunc, _ = env.step(a)
            times[k], cpu[k] = time.perf_counter() - t0, time.thread_time() - c0
            if term or trunc or k == steps - 1:
                physics += data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration
            if term or trunc:
                obs, _ = env.reset(options={"noise": "test"})
                expert.reset(obs)
    finally:
        mujoco.set_mjcb_time(None)
    return {**_summary(times, cpu), "physics_share": physics / times.sum()}


def _bench_raw(steps: int, seed: int) -> dict:
    import mujoco

    from bdi_ppl.envs.arm import CartesianVelocityController, build_arm_spec, set_arm_pose

    model = build_arm_spec().compile()
    data = mujoco.MjData(model)
    ctrl = CartesianVelocityController(model)
    n = int(round(ctrl.config.control_dt / model.opt.timestep))
    rng = np.random.default_rng(seed)
    times, cpu = np.empty(steps), np.empty(steps)
    for k in range(steps):
        if k % 100 == 0:
            set_arm_pose(model, data)
            ctrl.reset(data)
        if k % 20 == 0:
            v = rng.uniform(-0.1, 0.1, 3)
        t0, c0 = time.perf_counter(), time.thread_time()
        ctrl.apply(data, ctrl.command(data, v))
        mujoco.mj_step(model, data, nstep=n)
        mujoco.mj_forward(model, data)
        times[k], cpu[k] = time.perf_counter() - t0, time.thread_time() - c0
    return _summary(times, cpu)


def tracking(speed: float, steps: int) -> dict:
    """Worst tracking errors over 10 directions (module docstring) at ``speed`` m/s for ``steps`` steps."""
    import mujoco

    from bdi_ppl.envs.arm import CartesianVelocityController, build_arm_spec, set_arm_pose
    from bdi_ppl.envs.arm.controller import rotvec_error

    model = build_arm_spec().compile()
    data = mujoco.MjData(model)
    ctrl = CartesianVelocityController(model)
    n, dt = int(round(ctrl.config.control_dt / model.opt.timestep)), ctrl.config.control_dt
    dirs = [np.eye(3)[i] * s for i in range(3) for s in (1.0, -1.0)] + [
        u / np.linalg.norm(u) for u in np.random.default_rng(0).normal(size=(4, 3))]
    worst = {"line_mm": 0.0, "direction_deg": 0.0, "speed_pct": 0.0, "orientation_mrad": 0.0}
    for u in dirs:
        set_arm_pose(model, data)
        ctrl.reset(data)
        x0, R0 = ctrl.site_pose(data)
        xs, drift = [x0], 0.0
        for _ in range(steps):
            ctrl.apply(data, ctrl.command(data, speed * u))
            mujoco.mj_step(model, data, nstep=n)
            mujoco.mj_forward(model, data)
            x, R = ctrl.site_pose(data)
            xs.append(x)
            drift = max(drift, float(np.linalg.norm(rotvec_error(R0, R))))
        xs = np.array(xs)
        line = np.linalg.norm(xs - (x0 + np.outer(np.arange(steps + 1) * dt, speed * u)), axis=1).max()
        disp = xs[-1] - xs[5]
        ang = np.degrees(np.arccos(np.clip(disp @ u / np.linalg.norm(disp), -1.0, 1.0)))
        sp = abs(np.linalg.norm(disp) / (speed * (steps - 5) * dt) - 1.0)
        for key, val in (("line_mm", 1e3 * line), ("direction_deg", ang), ("speed_pct", 100 * sp),
                         ("orientation_mrad", 1e3 * drift)):
            worst[key] = max(worst[key], float(val))
    return worst


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-tracking", dest="tracking", action="store_false")
    ap.add_argument("--tasks", nargs="+", default=["ur5e_shaft_insertion"],
                    help="registered UR5e tasks whose expert-driven step is timed (test start noise)")
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    out: dict = {}
    with threadpool_limits(limits=1):
        _bench_raw(200, args.seed)  # warm up
        out["env_step"] = _bench_env(args.steps, args.seed, resting_object=False)
        out["env_step_resting"] = _bench_env(args.steps, args.seed, resting_object=True)
        out["raw_step"] = _bench_raw(args.steps, args.seed)
        for task in args.tasks:
            out[f"{task}_step"] = _bench_task(task, args.steps, args.seed)
        print(f"one control step (0.05 s = 25 x 2 ms substeps), {args.steps} steps, single thread:")
        for key, label in (("env_step", "ArmEnv.step (controller + substeps + contact checks)"),
                           ("env_step_resting", "ArmEnv.step, plus a cube resting on the floor"),
                           ("raw_step", "controller + mj_step(nstep=25) + mj_forward"),
                           *((f"{t}_step", f"{t} step, driven by its expert") for t in args.tasks)):
            r = out[key]
            share = f"   in mj_step {100 * r['physics_share']:.0f} %" if "physics_share" in r else ""
            print(f"  {label:<55s} mean {r['mean_ms']:.3f} ms   p95 {r['p95_ms']:.3f} ms   "
                  f"CPU {r['cpu_ms']:.3f} ms{share}")
        if args.tracking:
            print("tracking from home, worst of 10 directions:")
            for speed, steps in ((0.05, 30), (0.1, 30), (0.2, 15), (0.2, 30)):
                w = tracking(speed, steps)
                out[f"tracking_{speed}_{steps}"] = w
                print(f"  {speed:.2f} m/s x {steps:2d} steps ({100 * speed * steps * 0.05:4.1f} cm): "
                      f"line {w['line_mm']:.2f} mm  direction {w['direction_deg']:.3f} deg  "
                      f"speed {w['speed_pct']:.2f} %  orientation {w['orientation_mrad']:.2f} mrad")
    return out


if __name__ == "__main__":
    main()
