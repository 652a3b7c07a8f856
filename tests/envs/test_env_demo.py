"""Smoke test of the demo machinery (bdi_ppl/demo.py) on a cheap step subset."""

from __future__ import annotations

import re

import pytest

from bdi_ppl.demo import DEMO_STEPS, DemoContext, add_demo_step, markdown_table, run_demo


def test_demo_tasks_step_writes_a_figure_and_a_summary(tmp_path) -> None:
    ctx = run_demo(tmp_path, seed=0, quick=True, steps=["tasks"])
    assert (tmp_path / "tasks.png").exists() and (tmp_path / "summary.md").exists()
    assert [p.name for p in ctx.figures] == ["tasks.png"]
    assert "## Timing" in (tmp_path / "summary.md").read_text()


def test_steps_can_be_appended(tmp_path) -> None:
    seen = []

    def extra(ctx: DemoContext) -> None:
        seen.append(ctx.rng("extra").integers(1000))
        ctx.add_section("Extra", markdown_table(["a", "b"], [[1, 0.5]]))

    add_demo_step("extra_for_test", extra)
    try:
        ctx = run_demo(tmp_path, seed=3, steps=["extra_for_test"])
        run_demo(tmp_path, seed=3, steps=["extra_for_test"])
        assert seen[0] == seen[1]
        assert "| 1 | 0.500 |" in ctx.sections[0]
        with pytest.raises(ValueError, match="already"):
            add_demo_step("extra_for_test", extra)
    finally:
        DEMO_STEPS[:] = [s for s in DEMO_STEPS if s[0] != "extra_for_test"]
    with pytest.raises(ValueError, match="steps"):
        run_demo(tmp_path, steps=["nope"])


def test_arm_task_names_are_every_robot_task_with_no_2d_layout() -> None:
    from bdi_ppl.demo import arm_task_names
    from bdi_ppl.envs import TASKS

    names = arm_task_names()
    assert names == [n for n, spec in TASKS.items() if not spec.layout]
    assert names[:2] == ["peg_insert_side", "assembly"]  # metaworld's Sawyer tasks, then the UR5e ones
    assert "ur5e_shaft_reach" in names and "ur5e_ring_threading_sim" in names and "ur5e_shaft_insertion" in names
    assert "wall_wide" not in names and "aperture" not in names


def test_arm_tasks_step_renders_and_tabulates_a_metaworld_and_a_ur5e_task(tmp_path) -> None:
    from bdi_ppl.demo import step_arm_tasks

    ctx = DemoContext(out=tmp_path, seed=0, quick=True)
    tasks = ["peg_insert_side", "ur5e_shaft_reach"]
    step_arm_tasks(ctx, tasks=tasks, episodes=2)
    png = tmp_path / "tasks_arm.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert ctx.figures == [png]
    (section,) = ctx.sections
    rows = [line for line in section.splitlines() if line.startswith(tuple(f"| {t} " for t in tasks))]
    assert [r.split(" | ")[0][2:] for r in rows] == tasks
    for name, row in zip(tasks, rows, strict=True):
        assert re.search(rf"\| {name} \| 2 \| [0-2]/2 \|", row)
        assert ctx.results[f"arm_experts/{name}"]["success"] == row.split(" | ")[2]
    with pytest.raises(ValueError, match="robot-arm tasks"):
        step_arm_tasks(ctx, tasks=["wall_wide"])
