"""A UR5e with a parallel gripper as a MuJoCo model of our own, built in Python with ``mujoco.MjSpec``.

**Why MjSpec, not a stored ``.xml``.** Every number comes from one place (the DH table, masses, centres
of mass and inertias in :mod:`bdi_ppl.envs.arm.kinematics`), so the MuJoCo body tree *is* the DH chain by
construction and cannot drift from the FK the tests compare it with; a task adds its scene (obstacles,
objects, targets) to the same spec before compiling (:class:`~bdi_ppl.envs.arm.env.ArmEnv` calls
``build_scene(spec)``), so there is no XML merging; and no package-data files are needed.

**Kinematics.** Body ``link{i}`` (``i = 1 … 6``) has the frame ``{}^0T_{i-1}\\,R_z(q_i)``: its hinge is
its own z axis, and its child sits at the fixed rest of the DH transform, ``T_z(d_i) T_x(a_i) R_x(α_i)``.
So ``link{i}``'s frame carried by ``T_z(d_i) T_x(a_i) R_x(α_i)`` is DH frame ``i``, the site ``ee`` (on
``link6`` at ``(0, 0, d6)``) is the flange frame ``{}^0T_6`` and the site ``tcp`` is
``{}^0T_6\\,T_z(\\text{tool\\_offset})``. The robot base is the world origin (z up); the floor plane
``floor`` is z = 0 (the table top the robot stands on).

**Dynamics.** Link masses and centres of mass are UR's published ones; inertia tensors are UR's ROS 2
description values (see :mod:`~bdi_ppl.envs.arm.kinematics`), rotated from the DH link frame into the body
frame. Joint limits ±2π (elbow ±π), velocity limits π rad/s (180°/s, all joints) and torque limits 150 N·m
(joints 1–3) / 28 N·m (joints 4–6) are UR's published e-Series values (UR5e user manual; UR "max. joint
torques" article). Rotor inertia (``armature`` 0.1 kg m²) is the value MuJoCo Menagerie's UR5e model uses;
UR publishes none. Arm and gripper bodies are gravity-compensated (``gravcomp = 1``; a UR controller
compensates gravity with its own dynamic model), so the servo gains set the tracking alone.

**Joint servo** (per joint, two actuators sharing one control, the commanded joint velocity
``u = q̇*``): an integrated-velocity position servo ``pos_<joint>`` (MuJoCo ``intvelocity``: its activation
``q_ref`` integrates ``u`` and is clamped to the joint range) and a velocity feed-forward ``vel_<joint>``:

.. math::
    \\dot q_{ref} = u, \\qquad τ = \\mathrm{clip}\\big(k_p (q_{ref} − q) + k_v (u − \\dot q), ±τ_{max}\\big),

``k_p`` = 4000 N·m/rad, ``k_v`` = 400 N·m·s/rad on joints 1–3, 500 / 20 on joints 4–6 (``SERVO_GAINS``);
τ_max is the joint's torque limit (``actuatorfrcrange``). A ramp of ``q_ref`` is tracked without lag in
steady state (the velocity term feeds it forward). Passive joint damping is small (``JOINT_DAMPING``).
The physics runs at ``timestep`` = 2 ms with MuJoCo's ``implicitfast`` integrator.

**Collision geometry** (no meshes: the primitives *are* the links). Each link is a union of cylinders
(joint housings, coaxial with the joint axes) and capsules (the upper-arm and forearm tubes, on the
lateral offsets of the real arm: 0.138 m and 0.007 m along the joint-2/3 axes, whose difference and the
wrist's 0.127 m give d4 = 0.1333 m); radii 0.075 m (base), 0.06 m (shoulder), 0.055 m (elbow), 0.045 m
(upper-arm tube, wrists), 0.038 m (forearm tube), from the UR5e's outline drawing. ``tests/envs/arm``
checks that every link's geoms contain its published centre of mass, that every joint axis runs through the
geoms of both links it joins, and that the zero and home poses are free of contacts.

**Gripper** (a generic parallel gripper standing in for the thesis's, dimensions of a Robotiq 2F-85: 85 mm
stroke, 0.9 kg): a body ``gripper`` on the flange (a cylinder and a palm box), two fingers ``finger_left``
/ ``finger_right`` on slide joints along the flange x axis, coupled by a stiff joint equality so that one
position actuator ``gripper`` drives both (finger opening per side 0 … ``FINGER_STROKE``, k_p = 1000 N/m,
k_v = 50 N·s/m, ±50 N; :class:`~bdi_ppl.envs.arm.env.ArmEnv` moves its target at ``FINGER_SPEED`` = 0.1 m/s,
so a closed gripper squeezes an object 4 cm wide with k_p × 0.02 m = 20 N).
The tool centre point ``tcp`` is the middle of the finger pads, ``tool_offset`` = 0.12 m from the flange.
For grasping see :mod:`bdi_ppl.envs.arm.grasp` (:func:`add_graspable` adds a disabled weld per object).

>>> spec = build_arm_spec()
>>> model = spec.compile()
>>> model.nu, model.nq   # 12 joint actuators + 1 gripper; 6 arm joints + 2 fingers
(13, 8)
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bdi_ppl.envs.arm.kinematics import (
    DH_A,
    DH_ALPHA,
    DH_D,
    JOINT_NAMES,
    LINK_COM,
    LINK_INERTIA,
    LINK_MASS,
    N_JOINTS,
)

__all__ = ["ARM_JOINT_NAMES", "BODY_NAMES", "FINGER_SPEED", "FINGER_STROKE", "HOME_Q", "JOINT_DAMPING", "JOINT_LIMITS",
           "OBSTACLE_PREFIX", "SERVO_GAINS", "TOOL_OFFSET", "TORQUE_LIMITS", "VELOCITY_LIMITS", "ArmModelConfig",
           "add_box_obstacle", "build_arm_spec", "link_geoms", "set_arm_pose", "solve_ik"]

ARM_JOINT_NAMES = JOINT_NAMES
#: bodies of the arm, base first; link{i} carries joint i.
BODY_NAMES = ("base", "link1", "link2", "link3", "link4", "link5", "link6")
#: joint position limits (rad): ±2π, elbow ±π (UR5e e-Series; the elbow cannot turn further physically).
JOINT_LIMITS = np.array([[-2 * np.pi, 2 * np.pi]] * 2 + [[-np.pi, np.pi]] + [[-2 * np.pi, 2 * np.pi]] * 3)
#: joint velocity limits (rad/s): 180 °/s on every joint (UR5e user manual).
VELOCITY_LIMITS = np.full(N_JOINTS, np.pi)
#: joint torque limits (N·m): 150 (size-3 joints 1–3), 28 (size-1 wrists) — UR's "max. joint torques".
TORQUE_LIMITS = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
#: (k_p N·m/rad, k_v N·m·s/rad) of the integrated-velocity servo and its velocity feed-forward, per joint.
SERVO_GAINS = np.array([[4000.0, 400.0]] * 3 + [[500.0, 20.0]] * 3)
#: passive viscous damping (N·m·s/rad) per joint (friction; ours, UR publishes none).
JOINT_DAMPING = np.array([5.0, 5.0, 5.0, 1.0, 1.0, 1.0])
ARMATURE = 0.1  # kg m², MuJoCo Menagerie's UR5e value
#: a home pose (rad): tool pointing straight down, tcp at (−0.4919, −0.1333, 0.3679) m.
HOME_Q = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
TOOL_OFFSET = 0.12  # m, flange to the middle of the finger pads
FINGER_STROKE = 0.0425  # m per finger (85 mm total opening)
FINGER_SPEED = 0.1  # m/s, the rate at which ArmEnv moves the finger target (Robotiq 2F-85: 20–150 mm/s)
#: geoms whose name starts with this are obstacles (a contact with the robot or a held object is a collision).
OBSTACLE_PREFIX = "obstacle"

_ARM_RGBA = (0.75, 0.78, 0.8, 1.0)
_JOINT_RGBA = (0.35, 0.55, 0.75, 1.0)
_GRIPPER_RGBA = (0.15, 0.15, 0.15, 1.0)


@dataclass(frozen=True)
class ArmModelConfig:
    """Options of :func:`build_arm_spec` (SI units)."""

    timestep: float = 0.002  # s, physics step
    tool_offset: float = TOOL_OFFSET  # m, flange → tcp along the flange z axis
    floor: bool = True  # add the plane z = 0 (named "floor")
    camera_pos: tuple[float, float, float] = (0.9, 0.9, 0.9)  # the fixed camera "scene" (m)
    camera_target: tuple[float, float, float] = (-0.35, -0.1, 0.2)  # the point it looks at (m)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.timestep) and 0 < self.timestep <= 0.01):
            raise ValueError(f"timestep must be in (0, 0.01] s; got {self.timestep!r}")
        if not (np.isfinite(self.tool_offset) and 0 <= self.tool_offset <= 0.5):
            raise ValueError(f"tool_offset must be in [0, 0.5] m; got {self.tool_offset!r}")


def _quat_x(angle: float) -> list[float]:
    return [np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0]


def _fixed(i: int) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation of ``T_z(d_i) T_x(a_i) R_x(α_i)`` (link i body frame → DH frame i)."""
    c, s = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), np.array([DH_A[i], 0.0, DH_D[i]])


#: collision/visual primitives per link, in DH link frame i coordinates: (kind, from, to, radius).
#: "cyl" = cylinder, "cap" = capsule; from/to are the axis end points (m).
_LINK_PRIMITIVES: dict[int, list[tuple[str, tuple, tuple, float]]] = {
    0: [("cyl", (0, -0.075, 0), (0, 0.0, 0), 0.06),           # joint-1 housing (vertical)
        ("cyl", (0, 0, -0.065), (0, 0, 0.09), 0.06)],         # joint-2 housing (shoulder side)
    1: [("cyl", (0.425, 0, 0.09), (0.425, 0, 0.195), 0.06),   # joint-2 housing (upper-arm side)
        ("cap", (0.38, 0, 0.138), (0.045, 0, 0.138), 0.045),  # upper-arm tube
        ("cyl", (0, 0, 0.085), (0, 0, 0.195), 0.055)],        # joint-3 housing (upper-arm side)
    2: [("cyl", (0.3922, 0, -0.045), (0.3922, 0, 0.085), 0.055),  # joint-3 housing (forearm side)
        ("cap", (0.35, 0, 0.007), (0.04, 0, 0.007), 0.038),       # forearm tube
        ("cyl", (0, 0, -0.045), (0, 0, 0.085), 0.045)],           # joint-4 housing (forearm side)
    3: [("cyl", (0, -0.058, 0), (0, 0.045, 0), 0.045),        # joint-4 housing (wrist-1 side)
        ("cyl", (0, 0, 0.0), (0, 0, 0.06), 0.045)],           # joint-5 housing (wrist-1 side)
    4: [("cyl", (0, 0.045, 0), (0, -0.045, 0), 0.045),         # joint-5 housing (wrist-2 side)
        ("cyl", (0, 0, 0.0), (0, 0, 0.06), 0.045)],           # joint-6 housing (wrist-2 side)
    5: [("cyl", (0, 0, -0.044), (0, 0, 0.0), 0.045)],         # wrist-3 housing and flange
}


def link_geoms(i: int) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
    """Link ``i + 1``'s primitives (0-based ``i``) in DH link-frame coordinates: (kind, from, to, radius) (m)."""
    return [(k, np.asarray(a, float), np.asarray(b, float), r) for k, a, b, r in _LINK_PRIMITIVES[i]]


def _add_segment(body: mujoco.MjsBody, name: str, kind: str, a: np.ndarray, b: np.ndarray, radius: float,
                 rgba: tuple) -> None:
    g = body.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_CYLINDER if kind == "cyl" else mujoco.mjtGeom.mjGEOM_CAPSULE
    g.fromto = np.r_[a, b]
    g.size = [radius, 0.0, 0.0]
    g.rgba = rgba
    g.mass = 0.0  # explicit body inertials; the geoms carry no mass
    g.density = 0.0


def _add_inertial(body: mujoco.MjsBody, i: int) -> None:
    R, t = _fixed(i)
    ixx, iyy, izz, ixy, ixz, iyz = LINK_INERTIA[i]
    I_dh = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    I_body = R @ I_dh @ R.T
    body.explicitinertial = True
    body.mass = float(LINK_MASS[i])
    body.ipos = R @ LINK_COM[i] + t
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.fullinertia = [I_body[0, 0], I_body[1, 1], I_body[2, 2], I_body[0, 1], I_body[0, 2], I_body[1, 2]]


def _add_joint_servo(spec: mujoco.MjSpec, i: int) -> None:
    name = JOINT_NAMES[i]
    kp, kv = SERVO_GAINS[i]
    pos = spec.add_actuator()
    pos.name = f"pos_{name}"
    pos.target = name
    pos.trntype = mujoco.mjtTrn.mjTRN_JOINT
    pos.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
    pos.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    pos.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    pos.gainprm[0] = kp
    pos.biasprm[:3] = [0.0, -kp, 0.0]
    pos.actlimited = True
    pos.actrange = JOINT_LIMITS[i]
    pos.ctrllimited = True
    pos.ctrlrange = [-VELOCITY_LIMITS[i], VELOCITY_LIMITS[i]]
    vel = spec.add_actuator()
    vel.name = f"vel_{name}"
    vel.target = name
    vel.trntype = mujoco.mjtTrn.mjTRN_JOINT
    vel.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    vel.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    vel.gainprm[0] = kv
    vel.biasprm[:3] = [0.0, 0.0, -kv]
    vel.ctrllimited = True
    vel.ctrlrange = [-VELOCITY_LIMITS[i], VELOCITY_LIMITS[i]]


def _add_gripper(spec: mujoco.MjSpec, flange: mujoco.MjsBody, tool_offset: float) -> None:
    grip = flange.add_body()
    grip.name = "gripper"
    grip.pos = [0.0, 0.0, DH_D[5]]
    grip.gravcomp = 1.0
    for name, gtype, size, pos, mass in (
            ("gripper_coupling", mujoco.mjtGeom.mjGEOM_CYLINDER, [0.04, 0.035, 0], [0, 0, 0.035], 0.5),
            ("gripper_palm", mujoco.mjtGeom.mjGEOM_BOX, [0.055, 0.02, 0.0125], [0, 0, 0.0825], 0.2)):
        g = grip.add_geom()
        g.name, g.type, g.size, g.pos, g.mass, g.rgba = name, gtype, size, pos, mass, _GRIPPER_RGBA
    pad_z = 0.095  # palm face (m from the flange); the finger pads span 0.095 … 0.145
    for side, sign in (("left", 1.0), ("right", -1.0)):
        f = grip.add_body()
        f.name = f"finger_{side}"
        f.pos = [0.0, 0.0, pad_z]
        f.gravcomp = 1.0
        j = f.add_joint()
        j.name = f"finger_{side}"
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = [sign, 0.0, 0.0]
        j.range = [0.0, FINGER_STROKE]
        j.limited = True
        j.damping = 5.0
        j.armature = 0.01
        g = f.add_geom()
        g.name = f"finger_{side}"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [0.006, 0.012, 0.025]
        g.pos = [sign * 0.006, 0.0, 0.025]
        g.mass = 0.1
        g.friction = [1.5, 0.005, 0.0001]
        g.condim = 4
        g.solref = [0.005, 1.0]  # stiffer pads than MuJoCo's default 0.02 s: ≈ 0.5 mm squeeze at 20 N
        g.rgba = (0.3, 0.3, 0.3, 1.0)
    eq = spec.add_equality()
    eq.name = "finger_coupling"
    eq.type = mujoco.mjtEq.mjEQ_JOINT
    eq.objtype = mujoco.mjtObj.mjOBJ_JOINT
    eq.name1, eq.name2 = "finger_right", "finger_left"
    eq.data[:5] = [0.0, 1.0, 0.0, 0.0, 0.0]  # q_right = q_left
    eq.solref = [0.004, 1.0]  # a stiff linkage: the default (0.02 s) lets the fingers differ by ~3 mm at 20 N
    eq.solimp = [0.95, 0.99, 0.001, 0.5, 2.0]
    act = spec.add_actuator()
    act.name = "gripper"
    act.target = "finger_left"
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    act.gainprm[0] = 1000.0
    act.biasprm[:3] = [0.0, -1000.0, -50.0]
    act.ctrllimited = True
    act.ctrlrange = [0.0, FINGER_STROKE]
    act.forcelimited = True
    act.forcerange = [-50.0, 50.0]
    site = grip.add_site()
    site.name = "tcp"
    site.pos = [0.0, 0.0, tool_offset]
    site.size = [0.006, 0, 0]
    site.rgba = (1.0, 0.2, 0.2, 1.0)


def build_arm_spec(config: ArmModelConfig | None = None) -> mujoco.MjSpec:
    """The UR5e + gripper scene as an (uncompiled) ``MjSpec``; add task geometry, then ``spec.compile()``.

    :param config: an :class:`ArmModelConfig` (defaults if None).
    """
    if config is not None and not isinstance(config, ArmModelConfig):
        raise TypeError(f"config must be an ArmModelConfig; got {type(config).__name__}")
    cfg = config or ArmModelConfig()
    spec = mujoco.MjSpec()
    spec.modelname = "ur5e_bdi_ppl"
    spec.compiler.degree = False
    spec.option.timestep = cfg.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    world = spec.worldbody
    light = world.add_light()
    light.pos, light.dir, light.diffuse = [0.0, 0.0, 2.5], [0.0, 0.0, -1.0], [0.8, 0.8, 0.8]
    if cfg.floor:
        floor = world.add_geom()
        floor.name, floor.type, floor.size = "floor", mujoco.mjtGeom.mjGEOM_PLANE, [2.0, 2.0, 0.05]
        floor.rgba = (0.55, 0.5, 0.45, 1.0)
    cam = world.add_camera()
    cam.name = "scene"
    cam.pos = list(cfg.camera_pos)
    fwd = np.asarray(cfg.camera_target, float) - np.asarray(cfg.camera_pos, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    mat = np.column_stack([right, up, -fwd])  # camera looks along its −z
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, mat.ravel())
    cam.quat = quat

    base = world.add_body()
    base.name = "base"
    g = base.add_geom()
    g.name, g.type, g.fromto, g.size, g.rgba = ("base", mujoco.mjtGeom.mjGEOM_CYLINDER, [0, 0, 0.0, 0, 0, 0.09],
                                                [0.075, 0, 0], _JOINT_RGBA)
    g.mass = 4.0  # UR's ROS description; irrelevant (the base is fixed)
    parent, pos, quat = base, np.zeros(3), [1.0, 0.0, 0.0, 0.0]
    for i in range(N_JOINTS):
        body = parent.add_body()
        body.name = BODY_NAMES[i + 1]
        body.pos, body.quat = pos, quat
        body.gravcomp = 1.0
        _add_inertial(body, i)
        j = body.add_joint()
        j.name = JOINT_NAMES[i]
        j.type = mujoco.mjtJoint.mjJNT_HINGE
        j.axis = [0.0, 0.0, 1.0]
        j.range = JOINT_LIMITS[i]
        j.limited = True
        j.armature = ARMATURE
        j.damping = float(JOINT_DAMPING[i])
        j.actfrclimited = True
        j.actfrcrange = [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]]
        R, t = _fixed(i)
        for k, (kind, a, b, r) in enumerate(link_geoms(i)):
            rgba = _ARM_RGBA if kind == "cap" else _JOINT_RGBA
            _add_segment(body, f"{BODY_NAMES[i + 1]}_{k}", kind, R @ a + t, R @ b + t, r, rgba)
        _add_joint_servo(spec, i)
        parent, pos, quat = body, np.array([DH_A[i], 0.0, DH_D[i]]), _quat_x(DH_ALPHA[i])
    exclude = spec.add_exclude()  # the base is welded to the world, so MuJoCo's parent filter does not apply
    exclude.bodyname1, exclude.bodyname2 = "base", "link1"
    ee = parent.add_site()
    ee.name = "ee"
    ee.pos = [0.0, 0.0, DH_D[5]]
    ee.size = [0.005, 0, 0]
    _add_gripper(spec, parent, cfg.tool_offset)
    return spec


def set_arm_pose(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray | None = None,
                 opening: float = FINGER_STROKE) -> None:
    """Put the arm at rest at joint vector ``q`` (rad; default ``HOME_Q``) with its servo references
    ``q_ref = q``, zero joint-velocity commands and the fingers at ``opening`` (m per finger, also the
    gripper's target); then ``mj_forward``. Other bodies keep their state."""
    q = HOME_Q if q is None else np.asarray(q, dtype=np.float64)
    if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q must be a finite joint vector of shape ({N_JOINTS},) in rad; got {q!r}")
    if np.any(q < JOINT_LIMITS[:, 0]) or np.any(q > JOINT_LIMITS[:, 1]):
        raise ValueError(f"q must lie within the joint limits {JOINT_LIMITS.tolist()}; got {q.tolist()}")
    if not (np.isfinite(opening) and 0 <= opening <= FINGER_STROKE):
        raise ValueError(f"opening must be in [0, {FINGER_STROKE}] m; got {opening!r}")
    for i, name in enumerate(JOINT_NAMES):
        j = model.joint(name)
        data.qpos[j.qposadr[0]] = q[i]
        data.qvel[j.dofadr[0]] = 0.0
        data.act[model.actuator_actadr[model.actuator(f"pos_{name}").id]] = q[i]
        data.ctrl[model.actuator(f"pos_{name}").id] = 0.0
        data.ctrl[model.actuator(f"vel_{name}").id] = 0.0
    for side in ("left", "right"):
        j = model.joint(f"finger_{side}")
        data.qpos[j.qposadr[0]] = opening
        data.qvel[j.dofadr[0]] = 0.0
    data.ctrl[model.actuator("gripper").id] = opening
    mujoco.mj_forward(model, data)


def add_box_obstacle(spec: mujoco.MjSpec, name: str, pos: np.ndarray, half_size: np.ndarray,
                     rgba: tuple = (0.1, 0.1, 0.1, 1.0)) -> mujoco.MjsGeom:
    """A fixed box obstacle (a world geom named ``obstacle_<name>``) at ``pos`` with ``half_size`` (m)."""
    pos, half = np.asarray(pos, float), np.asarray(half_size, float)
    if pos.shape != (3,) or half.shape != (3,) or not np.all(np.isfinite(np.r_[pos, half])) or np.any(half <= 0):
        raise ValueError(f"pos and half_size must be finite (3,) arrays, half_size > 0; got {pos!r}, {half!r}")
    g = spec.worldbody.add_geom()
    g.name = f"{OBSTACLE_PREFIX}_{name}"
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.pos, g.size, g.rgba = pos, half, rgba
    return g


def solve_ik(model: mujoco.MjModel, data: mujoco.MjData, site_id: int, target_pos: np.ndarray,
             target_R: np.ndarray, q0: np.ndarray, tol: float = 1e-7, max_iter: int = 200) -> tuple[np.ndarray, float]:
    """Damped Newton inverse kinematics of the arm joints for a site pose; ``data`` is a scratch MjData.

    Iterates ``q ← clip(q + J^⊤(JJ^⊤ + λ²I)^{-1} e)`` (λ = 0.01) with ``e`` the position and rotation-vector
    error (m, rad), steps capped at 0.2 rad, inside the joint limits. Returns ``(q, error norm)``; the
    caller decides whether the error is acceptable (an unreachable target ends at the nearest reachable
    pose, never NaN).
    """
    from bdi_ppl.envs.arm.rotations import rotvec_error

    qadr = np.array([model.joint(n).qposadr[0] for n in JOINT_NAMES])
    dof = np.array([model.joint(n).dofadr[0] for n in JOINT_NAMES])
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    q = np.array(q0, dtype=np.float64)
    err = np.inf
    for _ in range(max_iter):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        e = np.r_[target_pos - data.site_xpos[site_id], rotvec_error(target_R, data.site_xmat[site_id].reshape(3, 3))]
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
        J = np.vstack([jacp[:, dof], jacr[:, dof]])
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
        n = float(np.max(np.abs(dq)))
        if n > 0.2:
            dq *= 0.2 / n
        q = np.clip(q + dq, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
    return q, err
