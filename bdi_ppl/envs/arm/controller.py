"""Cartesian velocity control of the UR5e by damped least squares on ``mujoco.mj_jacSite``.

The thesis drives its UR5e with end-effector velocities (sections 3.5.2, 3.6, 4.5: "an action is defined as
the velocity of the robot arm in the x, y and z axes"). Once per control period ``Δt`` (``control_dt``,
default 0.05 s = 20 Hz, i.e. 25 physics substeps of 2 ms) the controller turns a commanded tool velocity
``v`` (m/s, world frame), optional angular rates ``ω`` (rad/s, world frame, only on ``rot_axes``) into a
joint-velocity command for the joint servos (:mod:`bdi_ppl.envs.arm.model`).

**Reference and feedback.** The controller keeps a pose reference ``(x_r, R_r)`` that integrates the
command, and drives the tool site towards it:

.. math::
    \\dot x^* = v + k_x (x_r − x), \\qquad
    ω^* = ω + k_R\\, \\log(R_r R^\\top)^\\vee, \\qquad
    x_r ← x_r + v Δt, \\quad R_r ← \\exp([ω]_× Δt)\\, R_r,

so when only xyz is commanded (``ω = 0``), ``R_r`` is the orientation at :meth:`reset` and the
``k_R`` term holds it (the orientation-hold term); the ``k_x`` term removes the drift that a pure
velocity command would accumulate. Both errors are leashed: ``‖x_r − x‖ ≤ max_position_error`` and
``‖log(R_r R^⊤)‖ ≤ max_orientation_error`` (the reference is pulled back to the leash), so a blocked
tool (an obstacle, the workspace boundary, a singularity) never winds the reference up.

**Damped least squares** (Nakamura & Hanafusa; Wampler) on the 6 × 6 site Jacobian ``J = [J_p; J_r]``
(``mj_jacSite``, arm joints only):

.. math::
    \\dot q = J^\\top (J J^\\top + λ^2 I)^{-1} \\begin{bmatrix} \\dot x^* \\\\ ω^* \\end{bmatrix},

with ``λ`` = ``damping`` (default 0.05; m and rad are mixed, as is usual for the UR's metre-scale arm).
Near a singularity ``‖q̇‖ ≤ ‖ẋ‖ / (2λ)``, and the limits below bound it regardless.

**Limits** (never NaN, never outside a limit): ``q̇`` is scaled down uniformly (direction kept) until
``|q̇_i| ≤ velocity_fraction · q̇_max,i``; then each joint is clipped so that the servo's position
reference ``q_ref`` stays ``limit_margin`` inside the joint range after ``Δt``; ``q_ref`` is leashed to
``|q_ref − q| ≤ max_joint_lead``; a non-finite result is replaced by 0 (and counted in ``n_nonfinite``).
The servo actuators also clamp ``q_ref`` to the joint range and ``u`` to ``±q̇_max``.

>>> import mujoco
>>> from bdi_ppl.envs.arm.model import build_arm_spec, set_arm_pose
>>> model = build_arm_spec().compile(); data = mujoco.MjData(model)
>>> set_arm_pose(model, data)
>>> ctrl = CartesianVelocityController(model); ctrl.reset(data)
>>> qdot = ctrl.command(data, np.array([0.1, 0.0, 0.0]))
>>> qdot.shape, bool(np.all(np.isfinite(qdot)))
((6,), True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from bdi_ppl.envs.arm.kinematics import JOINT_NAMES, N_JOINTS
from bdi_ppl.envs.arm.model import JOINT_LIMITS, VELOCITY_LIMITS
from bdi_ppl.envs.arm.rotations import quat_log, rotvec_error

_max_reduce = np.maximum.reduce


def _clip(x: np.ndarray, lo: np.ndarray | float, hi: np.ndarray | float) -> np.ndarray:
    """``np.clip(x, lo, hi)`` for ``lo <= hi`` (equal bit for bit on finite inputs; NaN propagates as in
    ``np.clip``) as two public ufuncs, without ``np.clip``'s per-call dispatch wrappers: the arm step calls it four
    times per control step on arrays of six."""
    return np.minimum(np.maximum(x, lo), hi)

__all__ = ["CartesianVelocityController", "ControllerConfig", "quat_log", "rotvec_error"]


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of :class:`CartesianVelocityController` (s, m, rad)."""

    control_dt: float = 0.05  # s, control period (20 Hz)
    damping: float = 0.05  # λ of the damped least squares
    position_gain: float = 10.0  # k_x, 1/s
    orientation_gain: float = 10.0  # k_R, 1/s
    max_position_error: float = 0.02  # m, leash of the position reference
    max_orientation_error: float = 0.2  # rad, leash of the orientation reference
    max_joint_lead: float = 0.1  # rad, leash of the servo reference q_ref − q
    limit_margin: float = 0.02  # rad, kept inside every joint limit
    velocity_fraction: float = 1.0  # fraction of the joint velocity limits the controller may use

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{f.name} must be a finite number > 0; got {v!r}")
        if self.position_gain * self.control_dt >= 1 or self.orientation_gain * self.control_dt >= 1:
            raise ValueError("position_gain and orientation_gain times control_dt must be < 1 (stable feedback); "
                             f"got {self.position_gain * self.control_dt}, {self.orientation_gain * self.control_dt}")
        if self.velocity_fraction > 1:
            raise ValueError(f"velocity_fraction must be in (0, 1]; got {self.velocity_fraction}")


def _exp(rotvec: np.ndarray) -> np.ndarray:
    """``exp([r]_×)`` as a rotation matrix [3, 3]."""
    angle = math.sqrt(rotvec.dot(rotvec))  # = np.linalg.norm
    if angle < 1e-15:
        return np.eye(3)
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, rotvec / angle, angle)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


class CartesianVelocityController:
    """Tool-velocity → joint-velocity control of the six arm joints (see the module docstring).

    :param model: a compiled model from :func:`~bdi_ppl.envs.arm.model.build_arm_spec` (+ a task scene).
    :param site: the controlled site, ``"tcp"`` (default; the finger-pad centre) or ``"ee"`` (the flange).
    :param config: a :class:`ControllerConfig` (defaults if None).
    """

    def __init__(self, model: mujoco.MjModel, site: str = "tcp", config: ControllerConfig | None = None) -> None:
        if config is not None and not isinstance(config, ControllerConfig):
            raise TypeError(f"config must be a ControllerConfig; got {type(config).__name__}")
        self.config = config or ControllerConfig()
        self.model = model
        try:
            self.site_id = model.site(site).id
        except KeyError as e:
            raise ValueError(f"site must be a site of the model, e.g. 'tcp' or 'ee'; got {site!r}") from e
        joints = [model.joint(n) for n in JOINT_NAMES]
        self.dof = np.array([j.dofadr[0] for j in joints])
        self.qadr = np.array([j.qposadr[0] for j in joints])
        self.pos_act = np.array([model.actuator(f"pos_{n}").id for n in JOINT_NAMES])
        self.vel_act = np.array([model.actuator(f"vel_{n}").id for n in JOINT_NAMES])
        self.act_adr = np.array([model.actuator_actadr[a] for a in self.pos_act])
        self.qdot_max = self.config.velocity_fraction * VELOCITY_LIMITS
        self.q_lo = JOINT_LIMITS[:, 0] + self.config.limit_margin
        self.q_hi = JOINT_LIMITS[:, 1] - self.config.limit_margin
        self._joint_lo, self._joint_hi = JOINT_LIMITS[:, 0].copy(), JOINT_LIMITS[:, 1].copy()
        self._neg_qdot_max = -self.qdot_max
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self.x_ref = np.zeros(3)
        self.R_ref = np.eye(3)
        self.n_nonfinite = 0
        self._lam2I = self.config.damping ** 2 * np.eye(6)

    # ------------------------------------------------------------------ state
    def reset(self, data: mujoco.MjData) -> None:
        """Set the reference to the site's current pose (``data`` must be ``mj_forward``-ed)."""
        self.x_ref = data.site_xpos[self.site_id].copy()
        self.R_ref = data.site_xmat[self.site_id].reshape(3, 3).copy()
        self.n_nonfinite = 0

    def get_state(self) -> dict[str, Any]:
        """The reference pose ``x_ref`` [3] (m) and ``R_ref`` [3, 3] (copies)."""
        return {"x_ref": self.x_ref.copy(), "R_ref": self.R_ref.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        x, R = np.asarray(state["x_ref"], dtype=np.float64), np.asarray(state["R_ref"], dtype=np.float64)
        if x.shape != (3,) or R.shape != (3, 3) or not np.all(np.isfinite(np.concatenate((x, R.ravel())))):
            raise ValueError(f"state must hold a finite x_ref [3] and R_ref [3, 3]; got {x.shape}, {R.shape}")
        self.x_ref, self.R_ref = x.copy(), R.copy()

    # ------------------------------------------------------------------ control
    def site_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The controlled site's position [3] (m) and rotation matrix [3, 3] (copies)."""
        return data.site_xpos[self.site_id].copy(), data.site_xmat[self.site_id].reshape(3, 3).copy()

    def jacobian(self, data: mujoco.MjData) -> np.ndarray:
        """``[J_p; J_r]`` [6, 6] of the site w.r.t. the arm joints (``mj_jacSite``)."""
        mujoco.mj_jacSite(self.model, data, self._jacp, self._jacr, self.site_id)
        return np.vstack([self._jacp[:, self.dof], self._jacr[:, self.dof]])

    def command(self, data: mujoco.MjData, v: np.ndarray, omega: np.ndarray | None = None) -> np.ndarray:
        """The joint-velocity command ``q̇`` [6] (rad/s) for one control period; advances the reference.

        :param data: the current (``mj_forward``-ed) data; its servo references ``q_ref`` are leashed here.
        :param v: tool velocity (m/s, world frame) [3].
        :param omega: tool angular velocity (rad/s, world frame) [3]; None = 0 (hold the orientation).
        """
        cfg, dt = self.config, self.config.control_dt
        v = np.asarray(v, dtype=np.float64)
        omega = np.zeros(3) if omega is None else np.asarray(omega, dtype=np.float64)
        if v.shape != (3,) or omega.shape != (3,) or not np.isfinite(np.concatenate((v, omega))).all():
            raise ValueError(f"v and omega must be finite arrays of shape (3,); got {v!r}, {omega!r}")
        x, R = data.site_xpos[self.site_id], data.site_xmat[self.site_id].reshape(3, 3)
        # leash the references (pull them back towards the actual pose)
        ex = self.x_ref - x
        nx = math.sqrt(ex.dot(ex))  # = np.linalg.norm(ex), bit for bit
        if nx > cfg.max_position_error:
            ex *= cfg.max_position_error / nx
            self.x_ref = x + ex
        er = rotvec_error(self.R_ref, R)
        nr = math.sqrt(er.dot(er))
        if nr > cfg.max_orientation_error:
            er *= cfg.max_orientation_error / nr
            self.R_ref = _exp(er) @ R
        twist = np.concatenate((v + cfg.position_gain * ex, omega + cfg.orientation_gain * er))
        J = self.jacobian(data)
        qdot = J.T @ np.linalg.solve(J @ J.T + self._lam2I, twist)
        # advance the reference by the command
        self.x_ref = self.x_ref + v * dt
        if omega.any():
            self.R_ref = _exp(omega * dt) @ self.R_ref
        return self.limit(data, qdot)

    def release_along(self, data: mujoco.MjData, normal: np.ndarray) -> None:
        """Drop the part of the position error ``x_ref − x`` that points along ``normal`` (unit, world), so a
        tool pressed against a surface stops pushing into it (used by the env's "reverse" contact response)."""
        n = np.asarray(normal, dtype=np.float64)
        x = data.site_xpos[self.site_id]
        into = float((self.x_ref - x) @ n)
        if into > 0:
            self.x_ref = self.x_ref - into * n

    def limit(self, data: mujoco.MjData, qdot: np.ndarray) -> np.ndarray:
        """Apply the velocity, position and lead limits (module docstring) to ``qdot``; leashes ``q_ref``."""
        if not np.isfinite(qdot).all():
            self.n_nonfinite += 1
            qdot = np.zeros(N_JOINTS)
        ratio = float(_max_reduce(np.abs(qdot) / self.qdot_max))
        if ratio > 1.0:
            qdot = qdot / ratio
        q = data.qpos[self.qadr]
        lead = self.config.max_joint_lead
        q_ref = _clip(data.act[self.act_adr], q - lead, q + lead)
        q_ref = _clip(q_ref, self._joint_lo, self._joint_hi)
        data.act[self.act_adr] = q_ref
        dt = self.config.control_dt
        lo = np.minimum((self.q_lo - q_ref) / dt, 0.0)  # when outside the margin, never push further out
        hi = np.maximum((self.q_hi - q_ref) / dt, 0.0)
        return _clip(_clip(qdot, lo, hi), self._neg_qdot_max, self.qdot_max)

    def apply(self, data: mujoco.MjData, qdot: np.ndarray) -> None:
        """Write ``qdot`` into the servo controls (both actuators of each joint)."""
        data.ctrl[self.pos_act] = qdot
        data.ctrl[self.vel_act] = qdot
