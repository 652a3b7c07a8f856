"""``make demo`` / ``bdi-ppl demo``: a short tour that writes pictures and prints markdown tables.

The demo is a list of steps, :data:`DEMO_STEPS`; each step is ``fn(ctx: DemoContext) -> None`` that
writes figures into ``ctx.out`` and adds a markdown section with :meth:`DemoContext.add_section`.
Later code appends its own steps (``add_demo_step("dp_onil", fn)``). Everything is seeded from
``seed``; each step gets its own generator from :meth:`DemoContext.rng`.

Current steps (chapter 3 / 4 tasks, section 3.5.1 and 4.4.1):

1. ``tasks`` — the three layouts with a few expert demonstrations coloured by speed (``tasks.png``).
2. ``experts`` — expert success rate, episode length and the speed ratio near apertures (within
   1 cm) vs open space.
3. ``disturbance`` — expert success under a constant injected disturbance ``ε ~ N(0, std² I)``
   (``disturbance.png``): the wide task tolerates it, the complex task does not (Figure 4.7).
4. ``intervention`` — the HG-DAgger oracle (``expert.would_intervene`` as the gate) rescuing a
   naive goal-seeking robot, states coloured by mode (``intervention.png``, Figure 3.3 style).
5. ``ch4_quick`` — the quick wall-avoidance (wide) study for BC, MGP-BC and MHGP-BDI
   (``experiments/ch4_wall_wide.toml``, ``[quick]``), its table and Figures 4.5–4.7.
6. ``ch3_quick`` — the quick aperture-passing study for DAgger, EnsembleDAgger and DP-OnIL_UCB
   (``experiments/ch3_aperture.toml``, ``[quick]``), its table and Figures 3.3–3.5.
7. ``arm_tasks`` — every registered robot-arm (MuJoCo 3-D) task (:func:`arm_task_names`: the registry rows with no
   2-D layout, i.e. metaworld's Sawyer tasks and the UR5e tasks) with one seeded expert demonstration rendered
   offscreen at its start, where it first comes near a clearance and at its end (``tasks_arm.png``), and the
   expert table (success, mean length, speed ratio near clearance; ``benchmarks/arm_experts.py`` measures the
   same on 100 episodes with disturbances: the UR5e tasks by default, any of them with ``--tasks``).
"""

from __future__ import annotations

import os
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DemoContext", "DemoStep", "DEMO_STEPS", "add_demo_step", "run_demo", "markdown_table",
           "draw_tasks", "DISTURBANCE_STDS",
           "arm_task_names", "draw_arm_tasks", "arm_expert_table"]

DISTURBANCE_STDS = (0.05, 0.1, 0.2)  # cm/step, per action dimension


@dataclass
class DemoContext:
    """What every demo step gets: the output folder, the seed, the size and the collected output."""

    out: Path
    seed: int
    quick: bool
    sections: list[str] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    results: dict[str, Any] = field(default_factory=dict)

    def rng(self, name: str) -> np.random.Generator:
        """A generator for the step ``name``, derived from ``seed`` (stable across runs)."""
        return np.random.default_rng([self.seed, zlib.crc32(name.encode())])

    def episodes(self, quick: int, full: int) -> int:
        return quick if self.quick else full

    def add_section(self, title: str, body: str) -> None:
        text = f"## {title}\n\n{body.strip()}\n"
        self.sections.append(text)
        print(text, flush=True)

    def add_figure(self, path: Path) -> None:
        self.figures.append(Path(path))


DemoStep = Callable[[DemoContext], None]


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub markdown table; floats get 3 significant decimals."""
    def fmt(v: Any) -> str:
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


# ---------------------------------------------------------------------- steps
def draw_tasks(path: str | Path, *, seed: int = 0, episodes: int = 4) -> Path:
    """Draw the three layouts with ``episodes`` expert demonstrations each, coloured by speed."""
    from bdi_ppl.envs import TASK_NAMES, make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.render import new_figure, plot_trajectories, save_figure
    from bdi_ppl.envs.rollout import collect

    fig, axes = new_figure(len(TASK_NAMES), size=4.6)
    for k, (ax, name) in enumerate(zip(axes, TASK_NAMES, strict=True)):
        env = make_task(name)
        demos = collect(env, make_expert(env, np.random.default_rng([seed, k])), episodes,
                        np.random.default_rng([seed, k, 1]))
        lay = env.layout
        widths = [a.width for a in lay.apertures]
        ws = " + ".join(f"{w:g}" for w in widths) if len(set(widths)) > 1 else f"{len(widths)}×{widths[0]:g}"
        title = f"{name}: {ws} cm apertures, T = {lay.max_steps}"
        plot_trajectories(lay, demos, ax=ax, title=title)
    return save_figure(fig, path)


def step_tasks(ctx: DemoContext) -> None:
    path = draw_tasks(ctx.out / "tasks.png", seed=ctx.seed)
    ctx.add_figure(path)
    ctx.add_section("Tasks", f"Layouts with expert demonstrations coloured by speed: `{path}`")


def step_experts(ctx: DemoContext) -> None:
    from bdi_ppl.envs import TASK_NAMES, make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.metrics import episode_stats
    from bdi_ppl.envs.rollout import collect

    n = ctx.episodes(100, 200)
    rows = []
    for name in TASK_NAMES:
        rng = ctx.rng(f"experts/{name}")
        env = make_task(name)
        demos = collect(env, make_expert(env, rng.spawn(1)[0]), n, rng)
        st = episode_stats(demos, env.layout)
        ctx.results[f"experts/{name}"] = st
        rows.append([name, n, st["success_rate"], st["mean_length"], st["speed_near"], st["speed_open"],
                     st["speed_ratio"]])
    ctx.add_section("Experts (train start noise, no disturbance)", markdown_table(
        ["task", "episodes", "success", "mean length (steps)", "speed ≤1 cm of aperture (cm/step)",
         "speed elsewhere (cm/step)", "ratio"], rows))


def step_disturbance(ctx: DemoContext) -> None:
    from bdi_ppl.envs import TASK_NAMES, make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.render import new_figure, plot_trajectories, save_figure
    from bdi_ppl.envs.rollout import collect
    from bdi_ppl.envs.wrappers import DisturbanceInjection

    n = ctx.episodes(50, 200)
    rows, drawn = [], {}
    for name in TASK_NAMES:
        row = [name]
        for std in DISTURBANCE_STDS:
            rng = ctx.rng(f"disturbance/{name}/{std}")
            env = DisturbanceInjection(make_task(name), std**2, rng.spawn(1)[0])
            demos = collect(env, make_expert(env, rng.spawn(1)[0]), n, rng)
            rate = float(demos.success.mean())
            ctx.results[f"disturbance/{name}/{std}"] = rate
            row.append(rate)
            if std == 0.1 and name != "aperture":
                drawn[name] = demos.select(demos.episode < 10)
        rows.append(row)
    ctx.add_section(f"Expert success under a constant disturbance ({n} episodes each)", markdown_table(
        ["task", *[f"std {s} cm/step" for s in DISTURBANCE_STDS]], rows))
    fig, axes = new_figure(len(drawn), size=4.6)
    for ax, (name, demos) in zip(axes, drawn.items(), strict=True):
        ok = int(demos.success[:10].sum())
        plot_trajectories(make_task(name).layout, demos, ax=ax, title=f"{name}, std 0.1: {ok}/10 succeed")
    ctx.add_figure(save_figure(fig, ctx.out / "disturbance.png"))


class _GoalSeeker:
    """A naive robot policy for the intervention demo: straight at the goal at ``speed`` cm/step."""

    def __init__(self, goal: Sequence[float], speed: float) -> None:
        self.goal, self.speed = np.asarray(goal, dtype=np.float64), speed

    def reset(self, rng: np.random.Generator | None = None) -> None:
        pass

    def act(self, state: np.ndarray) -> np.ndarray:
        d = self.goal - state
        return self.speed * d / max(float(np.linalg.norm(d)), 1e-9)

    def predict(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean = np.stack([self.act(s) for s in np.atleast_2d(states)])
        return mean, np.zeros_like(mean)


class _OracleGate:
    """HG-DAgger's gate: expert mode iff the expert would intervene (section 3.5)."""

    def __init__(self, expert: Any) -> None:
        self.expert = expert

    def reset(self) -> None:
        pass

    def __call__(self, state: np.ndarray) -> bool:
        return bool(self.expert.would_intervene(state))


def step_intervention(ctx: DemoContext) -> None:
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import EXPERT_CONFIGS, make_expert
    from bdi_ppl.envs.render import new_figure, plot_trajectories, save_figure
    from bdi_ppl.envs.rollout import collect
    from bdi_ppl.envs.wrappers import Intervention

    n = ctx.episodes(20, 100)
    names = ("aperture", "wall_wide", "wall_complex")
    fig, axes = new_figure(len(names), size=4.6)
    rows = []
    for ax, name in zip(axes, names, strict=True):
        rng = ctx.rng(f"intervention/{name}")
        env = make_task(name)
        expert = make_expert(env, rng.spawn(1)[0])
        robot = _GoalSeeker(env.layout.goal, speed=0.5 * EXPERT_CONFIGS[name].fast_speed)
        meta = Intervention(env, robot, expert, _OracleGate(expert), rng.spawn(1)[0])
        demos = collect(meta, None, n, rng)
        ints = [e["interventions"] for e in demos.metadata["episodes"]]
        rows.append([name, n, float(demos.success.mean()), float(demos.expert_mode.mean()), float(np.mean(ints))])
        plot_trajectories(env.layout, demos.select(demos.episode < 3), ax=ax, color_by="mode",
                          title=f"{name}: oracle gate, naive robot")
    ctx.add_figure(save_figure(fig, ctx.out / "intervention.png"))
    ctx.add_section("Intervention (HG-DAgger oracle gate, naive goal-seeking robot)", markdown_table(
        ["task", "episodes", "success", "expert-mode fraction", "interventions / episode"], rows))




def _quick_study(ctx: DemoContext, config: str, methods: Sequence[str], title: str) -> None:
    """Run a study config's ``[quick]`` variant for ``methods`` into ``ctx.out`` and draw its figures."""
    import sys

    from bdi_ppl.resources import config_path
    from bdi_ppl.study import run_study

    path = config_path(config)
    folder = run_study(path, out=ctx.out / path.stem, methods=list(methods), quick=True, print_table=False)
    root = str(Path(__file__).resolve().parent.parent)
    if root not in sys.path:  # a source checkout: paper_figures/ sits beside the package (a wheel installs it)
        sys.path.insert(0, root)
    from paper_figures import draw_all

    for fig in draw_all(folder):
        ctx.add_figure(fig)
    ctx.add_section(title, (folder / "summary.md").read_text().split("\n", 2)[-1])


def step_ch4_quick(ctx: DemoContext) -> None:
    _quick_study(ctx, "ch4_wall_wide.toml", ["BC", "MGP-BC", "MHGP-BDI"],
                 "Chapter 4 quick study (wall-avoidance wide; 1 seed, few iterations: indicative only)")


def step_ch3_quick(ctx: DemoContext) -> None:
    _quick_study(ctx, "ch3_aperture.toml", ["DAgger", "EnsembleDAgger", "DP-OnIL_UCB"],
                 "Chapter 3 quick study (aperture-passing; 1 seed, 2 iterations: indicative only)")


def arm_task_names() -> list[str]:
    """The registered robot-arm (MuJoCo 3-D) tasks, in registry order: every row with no 2-D layout
    (``TaskSpec.layout`` False), i.e. metaworld's Sawyer tasks and the UR5e tasks. Their envs take
    ``render_mode="rgb_array"``, ``render_width`` and ``render_height``."""
    from bdi_ppl.envs import TASKS

    return [n for n, spec in TASKS.items() if not spec.layout]


def _arm_names(tasks: Sequence[str] | None) -> list[str]:
    known = arm_task_names()
    names = known if tasks is None else list(tasks)
    if not names or any(n not in known for n in names):
        raise ValueError(f"tasks must be a non-empty list of robot-arm tasks {known}; got {tasks!r}")
    return names


def _arm_key_frames(name: str, seed: int, expert_rng: np.random.Generator, *, width: int = 320,
                    height: int = 240) -> tuple[list[tuple[str, np.ndarray]], dict[str, Any]]:
    """One expert episode of robot-arm task ``name`` (episode seed ``seed``, train start noise), rendered offscreen at
    its start, at the first state the registry's ``near`` hook calls near a clearance, and at its end."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.registry import near_clearance

    env = make_task(name, render_mode="rgb_array", render_width=width, render_height=height)
    try:
        obs, _ = env.reset(seed=int(seed), options={"noise": "train"})
        expert = make_expert(env, expert_rng)
        expert.reset(np.asarray(obs, dtype=np.float64).copy())
        frames = [("t = 0", env.render())]
        done, t, info = False, 0, {}
        while not done:
            s = np.asarray(obs, dtype=np.float64).copy()
            if len(frames) == 1 and t > 0 and bool(near_clearance(name, s[None])[0]):
                frames.append((f"t = {t}, near clearance", env.render()))
            obs, _, terminated, truncated, info = env.step(np.asarray(expert.act(s), dtype=np.float64))
            done, t = terminated or truncated, t + 1
        frames.append((f"t = {t}, {info.get('termination')}", env.render()))
    finally:
        env.close()
    return frames, {"seed": int(seed), "length": t, "success": bool(info.get("is_success", False))}


def draw_arm_tasks(path: str | Path, *, seed: int = 0, tasks: Sequence[str] | None = None) -> Path:
    """One panel per robot-arm task (default :func:`arm_task_names`): a seeded expert demonstration's key frames
    side by side (:func:`_arm_key_frames`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    os.environ.setdefault("MUJOCO_GL", "egl")  # before the envs import mujoco (bdi_ppl.envs.arm does too)
    names = _arm_names(tasks)
    fig = Figure(figsize=(10.5, 2.9 * len(names)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(names), 1, squeeze=False)
    for ax, name in zip(axes[:, 0], names, strict=True):
        rng = np.random.default_rng([seed, zlib.crc32(f"arm_tasks/{name}".encode())])
        frames, ep = _arm_key_frames(name, int(rng.integers(2**31)), rng.spawn(1)[0])
        h, w = frames[0][1].shape[:2]
        ax.imshow(np.concatenate([f for _, f in frames], axis=1))
        for j, (label, _) in enumerate(frames):
            ax.text(j * w + 6, 16, label, color="white", fontsize=8, bbox={"facecolor": "black", "alpha": 0.5})
        ax.set_title(f"{name}: expert, episode seed {ep['seed']}, {ep['length']} steps, "
                     f"{'success' if ep['success'] else 'failure'}", fontsize=9)
        ax.set_axis_off()
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def arm_expert_table(episodes: int, *, seed: int = 0, tasks: Sequence[str] | None = None) -> list[list[Any]]:
    """Rows ``[task, episodes, successes/episodes, mean length, max length, speed ratio]`` of the robot-arm
    experts (default :func:`arm_task_names`; train start noise), as ``benchmarks/arm_experts.py`` measures the UR5e
    ones (there: 100 episodes, seeds 0/1)."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.metrics import task_speed_ratio
    from bdi_ppl.envs.rollout import collect

    os.environ.setdefault("MUJOCO_GL", "egl")
    rows = []
    for name in _arm_names(tasks):
        rng = np.random.default_rng([seed, zlib.crc32(f"arm_experts/{name}".encode())])
        env = make_task(name)
        try:
            demos = collect(env, make_expert(env, rng.spawn(1)[0]), episodes, rng)
        finally:
            env.close()
        lengths = [e["length"] for e in demos.metadata["episodes"]]
        rows.append([name, episodes, f"{int(demos.success.sum())}/{episodes}", f"{np.mean(lengths):.1f}",
                     max(lengths), f"{task_speed_ratio(demos, name):.3f}"])
    return rows


def step_arm_tasks(ctx: DemoContext, *, tasks: Sequence[str] | None = None, episodes: int | None = None) -> None:
    """The ``arm_tasks`` step: ``tasks_arm.png`` and the robot-arm expert table, metaworld's and the UR5e tasks
    (``tasks``/``episodes`` narrow it)."""
    path = draw_arm_tasks(ctx.out / "tasks_arm.png", seed=ctx.seed, tasks=tasks)
    ctx.add_figure(path)
    n = episodes if episodes is not None else ctx.episodes(5, 20)
    rows = arm_expert_table(n, seed=ctx.seed, tasks=tasks)
    for r in rows:
        ctx.results[f"arm_experts/{r[0]}"] = {"success": r[2], "mean_length": float(r[3]), "speed_ratio": float(r[5])}
    ctx.add_section(f"Robot-arm tasks (metaworld Sawyer, UR5e): experts ({n} seeded episodes each, train start noise)",
                    f"One expert demonstration per task (start, first state near a clearance, end): `{path}`\n\n"
                    + markdown_table(["task", "episodes", "success", "mean length (steps)", "max length",
                                      "speed ratio near clearance / elsewhere"], rows))


DEMO_STEPS: list[tuple[str, DemoStep]] = [
    ("tasks", step_tasks),
    ("experts", step_experts),
    ("disturbance", step_disturbance),
    ("intervention", step_intervention),
    ("ch4_quick", step_ch4_quick),
    ("ch3_quick", step_ch3_quick),
    ("arm_tasks", step_arm_tasks),
]


def add_demo_step(name: str, fn: DemoStep) -> None:
    """Append a step to the demo (names must be unique)."""
    if not callable(fn):
        raise TypeError(f"fn must be callable (DemoContext -> None); got {type(fn).__name__}")
    if any(n == name for n, _ in DEMO_STEPS):
        raise ValueError(f"name {name!r} is already a demo step")
    DEMO_STEPS.append((name, fn))


def run_demo(out: str | Path = "runs/demo", seed: int = 0, quick: bool = True, *,
             steps: Sequence[str] | None = None) -> DemoContext:
    """Run the demo steps (all, or those named in ``steps``), print their tables, and write
    ``out/summary.md`` next to the figures. With ``quick=True`` the whole demo took 70 s on this project's
    2-core machine (``time make demo`` in a fresh clone with ``.venv`` in place; the two quick studies are
    60 s of it, the chapter-4 one 49 s since its mixtures warm-start from a uni-modal fit). That was measured
    before the ``arm_tasks`` step, which adds 25.8 s for its eight robot-arm tasks, metaworld's two and the six
    UR5e ones (``run_demo(steps=["arm_tasks"])`` under ``nice -n 10``, load average ≈ 3.5 from other work on the
    2 cores; 26.4 s wall with the imports; with the six UR5e tasks alone it was 21.5 s at load ≈ 5.5, and 8.4 s
    when first measured, with five UR5e tasks and less load)."""
    known = [n for n, _ in DEMO_STEPS]
    if steps is not None:
        bad = sorted(set(steps) - set(known))
        if bad:
            raise ValueError(f"steps has unknown name(s) {bad}; known: {known}")
    ctx = DemoContext(out=Path(out), seed=int(seed), quick=bool(quick))
    ctx.out.mkdir(parents=True, exist_ok=True)
    timings = []
    for name, fn in DEMO_STEPS:
        if steps is not None and name not in steps:
            continue
        t0 = time.perf_counter()
        fn(ctx)
        timings.append([name, round(time.perf_counter() - t0, 1)])
    ctx.add_section("Timing", markdown_table(["step", "seconds"], timings)
                    + "\n\nFigures: " + ", ".join(f"`{p}`" for p in ctx.figures))
    (ctx.out / "summary.md").write_text(f"# bdi_ppl demo (seed {seed}, quick={quick})\n\n" + "\n".join(ctx.sections))
    return ctx
