"""Gymnasium tasks, risk-sensitive algorithmic experts, wrappers and drawing.

The 2-D clearance-limited tasks are registered as ``bdi_ppl/aperture-v0``,
``bdi_ppl/wall_wide-v0``, ``bdi_ppl/wall_complex-v0`` and ``bdi_ppl/aperture-v1`` (task name
``"aperture_v1"``: the aperture task with inertia; importing this package registers them), and
metaworld's side peg insertion as ``bdi_ppl/peg_insert_side-v0``
(:mod:`bdi_ppl.envs.metaworld_insertion`, with a risk-sensitive scripted expert) and its assembly (a ring onto a
peg) as ``bdi_ppl/assembly-v0`` (:mod:`bdi_ppl.envs.metaworld_assembly`). The UR5e arm in MuJoCo
(model, Cartesian velocity control, a base env for the robot tasks) is :mod:`bdi_ppl.envs.arm`; its tasks are
``bdi_ppl/ur5e_shaft_reach-v0`` (chapter 4), ``bdi_ppl/ur5e_shaft_reach_ch3-v0`` (chapter 3) and
``bdi_ppl/ur5e_shaft_reach_ch3-v1`` (chapter 3, a post in the way) (:mod:`bdi_ppl.envs.arm.shaft_reach`),
``bdi_ppl/ur5e_table_sweep-v0``, ``bdi_ppl/ur5e_ring_threading-v0``, ``bdi_ppl/ur5e_ring_threading-v1`` (the
neighbouring peg in the way),
``bdi_ppl/ur5e_ring_threading_sim-v0`` and ``bdi_ppl/ur5e_shaft_insertion-v0``. Every task is a row of
:mod:`bdi_ppl.envs.registry` (:func:`make_task` builds any of them by name).

>>> from bdi_ppl.envs import make_task
>>> env = make_task("wall_wide")
>>> env.unwrapped.layout.max_steps
400
"""

from __future__ import annotations

from bdi_ppl.envs.geometry import Box
from bdi_ppl.envs.layouts import LAYOUTS, TASK_NAMES, Aperture, Layout, get_layout
from bdi_ppl.envs.registry import TASKS, TaskSpec, get_task, gym_id, make_task, register_task
from bdi_ppl.envs.task import ClearanceTaskEnv

__all__ = [
    "Aperture",
    "Box",
    "ClearanceTaskEnv",
    "LAYOUTS",
    "Layout",
    "TASKS",
    "TASK_IDS",
    "TASK_NAMES",
    "TaskSpec",
    "get_layout",
    "get_task",
    "make_task",
    "register_task",
    "task_id",
]

TASK_IDS: dict[str, str] = {name: gym_id(name) for name in TASK_NAMES}


def task_id(name: str) -> str:
    """The registered Gymnasium id of task ``name`` (any registered task), e.g. ``"bdi_ppl/aperture-v0"``."""
    return get_task(name).env_id


def _register() -> None:
    for name in TASK_NAMES:
        register_task(TaskSpec(name=name, env="bdi_ppl.envs.task:ClearanceTaskEnv",
                               expert="bdi_ppl.envs.experts:waypoint_expert", pos_dims=(0, 1),
                               env_kwargs={"layout": name}, layout=True, near="bdi_ppl.envs.experts:near_aperture",
                               units="cm", description=f"2-D clearance-limited task {name!r}"))
    # metaworld's peg-insert-side (MuJoCo) behind the same contract; string entry points keep
    # `import bdi_ppl.envs` from importing metaworld. Its state's hand is xyz: the speed uses all three.
    register_task(TaskSpec(name="peg_insert_side", env="bdi_ppl.envs.metaworld_insertion:MetaworldInsertionEnv",
                           expert="bdi_ppl.envs.metaworld_insertion:make_insertion_expert", pos_dims=(0, 1, 2),
                           near="bdi_ppl.envs.metaworld_insertion:near_mouth",
                           description="metaworld side peg insertion (a stand-in for 4.5.3)"))
    # metaworld's assembly (a ring onto a peg: the ring-threading skill) behind the same contract
    register_task(TaskSpec(name="assembly", env="bdi_ppl.envs.metaworld_assembly:MetaworldAssemblyEnv",
                           expert="bdi_ppl.envs.metaworld_assembly:make_assembly_expert", pos_dims=(0, 1, 2),
                           near="bdi_ppl.envs.metaworld_assembly:near_peg",
                           description="metaworld assembly-v3: a ring onto a peg (the skill of 3.6's ring threading), "
                                       "contact with the peg fails"))
    # … with the ring's start drawn too (3.5.2: "the ring ... randomly initialized")
    register_task(TaskSpec(name="assembly_v1", env="bdi_ppl.envs.metaworld_assembly:MetaworldAssemblyEnv",
                           expert="bdi_ppl.envs.metaworld_assembly:make_assembly_expert", pos_dims=(0, 1, 2),
                           env_kwargs={"ring_range": "random"},
                           near="bdi_ppl.envs.metaworld_assembly:near_peg",
                           description="metaworld assembly-v3 with the ring's start drawn (±5 cm in x and y): a ring "
                                       "onto a peg, contact with the peg fails"))
    # … and a wider peg, 4 mm of radial clearance in the ring's hole (metaworld's 9 mm; 3.6's ring threading 2 mm)
    register_task(TaskSpec(name="assembly_v2", env="bdi_ppl.envs.metaworld_assembly:MetaworldAssemblyEnv",
                           expert="bdi_ppl.envs.metaworld_assembly:make_assembly_expert", pos_dims=(0, 1, 2),
                           env_kwargs={"ring_range": "random", "peg_radius": 0.025},  # NARROW_PEG_RADIUS
                           near="bdi_ppl.envs.metaworld_assembly:near_peg",
                           description="metaworld assembly-v3 with the ring's start drawn and a 2.5 cm peg (4 mm "
                                       "radial clearance): a ring onto a peg, contact with the peg fails"))
    # the UR5e tasks (bdi_ppl.envs.arm): the tcp's xyz is the position; for the chapter-4 shaft reach the state's
    # first three coordinates (tcp − G_0) move exactly as the tcp (the shafts are fixed)
    for variant, name, pos, what in (("ch4", "ur5e_shaft_reach", (0, 1, 2), "chapter 4 (4.5.2): Q = 6, 400 steps"),
                                     ("ch3", "ur5e_shaft_reach_ch3", (6, 7, 8), "chapter 3 (3.6): Q = 12, 150 steps"),
                                     ("ch3_post", "ur5e_shaft_reach_ch3_v1", (6, 7, 8),
                                      "chapter 3 (3.6): Q = 12, 150 steps, free shafts behind a post"),
                                     ("ch3_gap", "ur5e_shaft_reach_ch3_v2", (6, 7, 8),
                                      "chapter 3 (3.6): Q = 12, 150 steps, the target behind a gap between two posts")):
        register_task(TaskSpec(name=name, env="bdi_ppl.envs.arm.shaft_reach:ShaftReachEnv",
                               expert="bdi_ppl.envs.arm.shaft_reach_expert:make_shaft_reach_expert", pos_dims=pos,
                               env_kwargs={"variant": variant}, near="bdi_ppl.envs.arm.shaft_reach:near_clearance",
                               route="bdi_ppl.envs.metrics:nearer_of_two_targets" if variant == "ch4" else None,
                               description=f"UR5e shaft reach, {what}"))
    # table sweep: all four coordinates (tool − gear 0, tool − gear 1) are positions; while a gear is pushed its
    # two coordinates stand still (it moves with the tool), so f_v then counts the motion relative to the other
    register_task(TaskSpec(name="ur5e_table_sweep", env="bdi_ppl.envs.arm.table_sweep:TableSweepEnv",
                           expert="bdi_ppl.envs.arm.table_sweep_expert:make_table_sweep_expert",
                           pos_dims=(0, 1, 2, 3), near="bdi_ppl.envs.arm.table_sweep:near_gear",
                           description="UR5e table sweep (4.5.1): Q = 4, xy action, 400 steps, friction train ≠ test"))
    # ring threading (3.6): the tcp's xyz (the ring moves with it, welded)
    register_task(TaskSpec(name="ur5e_ring_threading", env="bdi_ppl.envs.arm.ring_threading:RingThreadingEnv",
                           expert="bdi_ppl.envs.arm.ring_threading_expert:make_ring_threading_expert",
                           pos_dims=(6, 7, 8), near="bdi_ppl.envs.arm.ring_threading:near_peg",
                           description="UR5e ring threading (3.6): Q = 12, held ring, 2 mm clearance, 200 steps"))
    # its calibrated version: the neighbouring peg in line between the start and the target, passed round
    register_task(TaskSpec(name="ur5e_ring_threading_v1", env="bdi_ppl.envs.arm.ring_threading:RingThreadingEnv",
                           expert="bdi_ppl.envs.arm.ring_threading_expert:make_ring_threading_expert",
                           pos_dims=(6, 7, 8), env_kwargs={"variant": "round"},
                           near="bdi_ppl.envs.arm.ring_threading:near_peg",
                           description="UR5e ring threading (3.6): Q = 12, held ring, 2 mm clearance, 200 steps, "
                                       "the neighbouring peg in the way, passed round"))
    # its simulation version (3.5.2): grasp the ring first; 6-D action; the tcp's xyz is the position
    register_task(TaskSpec(name="ur5e_ring_threading_sim", env="bdi_ppl.envs.arm.ring_threading:RingThreadingSimEnv",
                           expert="bdi_ppl.envs.arm.ring_threading_sim_expert:make_ring_threading_sim_expert",
                           pos_dims=(6, 7, 8), near="bdi_ppl.envs.arm.ring_threading:near_sim",
                           description="UR5e ring threading, simulation (3.5.2): grasp then thread, 6-D action, "
                                       "200 steps, time limit the only failure"))
    # shaft insertion (4.5.3): the state is the tip relative to both mouths; its first three coordinates move as
    # the tip (the holes are fixed)
    register_task(TaskSpec(name="ur5e_shaft_insertion", env="bdi_ppl.envs.arm.shaft_insertion:ShaftInsertionEnv",
                           expert="bdi_ppl.envs.arm.shaft_insertion_expert:make_shaft_insertion_expert",
                           pos_dims=(0, 1, 2), near="bdi_ppl.envs.arm.shaft_insertion:near_hole",
                           route="bdi_ppl.envs.metrics:nearer_of_two_targets",
                           description="UR5e shaft insertion (4.5.3): Q = 6, held shaft, 1 mm clearance, contact "
                                       "reaction 'reverse', 400 steps"))


_register()
